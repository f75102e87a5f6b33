"""The jerk stage on the paper's example: duration with and without a jerk limit
and the stage's solve time, for j_max = 500, 1000 and 5000 mm/s^3."""

from __future__ import annotations

from itertools import pairwise
from pathlib import Path

__all__ = ["JERK_LIMITS", "bench_jerk"]

#: the jerk limits benchmarked, mm/s^3
JERK_LIMITS = (500.0, 1000.0, 5000.0)


def bench_jerk(problems: Path, quick: bool = False) -> dict:
    """Time the paper's optimal path with TOPP-RA, then with each jerk limit of
    :data:`JERK_LIMITS` (a_max = 100 mm/s^2, 100 Hz); print and return the figures.

    Returns
    -------
    dict
        ``toppra_s`` (the jerk-free duration, s) and, per jerk limit (mm/s^3), ``duration_s``,
        ``ratio`` (to the jerk-free duration), ``stage_s`` (the whole jerk stage: NLP build,
        IPOPT, verification), ``ipopt_s``, ``build_s``, ``iterations``, ``time_stretch``,
        ``stage_cpu_s`` and ``ipopt_cpu_s`` (this process's CPU time; wall clock otherwise).
    """
    from hybrid_opt.planners._optimal import plan_optimal
    from hybrid_opt.problem._loading import load_problem
    from hybrid_opt.runs._pipeline import timing_path
    from hybrid_opt.timing._time_optimal import time_optimal_profile

    problem = load_problem(problems / "paper.yaml")
    path, why = timing_path(problem, plan_optimal(problem))
    if path is None:
        print(f"jerk stage: the paper's optimal path cannot be timed ({why})")
        return {}
    base = time_optimal_profile(problem, path)
    out: dict = {"toppra_s": base.duration_s}
    print(
        f"jerk stage, paper's optimal path ({problem.timing.rate_hz:g} Hz, a_max "
        f"{problem.a_max.max():g} mm/s^2): TOPP-RA (no jerk limit) {base.duration_s:.3f} s"
    )
    limits = JERK_LIMITS[1:2] if quick else JERK_LIMITS
    for j_max in limits:
        prof = time_optimal_profile(problem, path, j_max=j_max)
        info = prof.jerk_info or {}
        row = {
            "duration_s": prof.duration_s,
            "ratio": prof.duration_s / base.duration_s,
            "stage_s": prof.jerk_time_s,
            "ipopt_s": info.get("solve_time_s"),
            "ipopt_cpu_s": info.get("solve_cpu_s"),
            "stage_cpu_s": info.get("stage_cpu_s"),
            "build_s": info.get("build_time_s"),
            "iterations": info.get("iterations"),
            "time_stretch": prof.time_stretch,
        }
        out[j_max] = row
        print(
            f"   j_max {j_max:6g} mm/s^3: duration {row['duration_s']:.3f} s = "
            f"x{row['ratio']:.3f} of TOPP-RA's (target <= x1.10 at 1000); jerk stage "
            f"{row['stage_s']:.2f} s (target <= 1 s: {row['stage_s']:.2f} of it; build "
            f"{row['build_s']:.2f} s, IPOPT {row['ipopt_s']:.2f} s, {row['iterations']} it; "
            f"CPU time: stage {row['stage_cpu_s']:.2f} s, IPOPT {row['ipopt_cpu_s']:.2f} s), "
            f"stretch {row['time_stretch']:.6f}, max jerk {prof.max_jerk_ratio:.6f} of the limit"
        )
    durations = [out[j]["duration_s"] for j in limits]
    falls = all(a >= b for a, b in pairwise(durations))
    print(f"   duration falls towards TOPP-RA's as j_max grows: {falls}")
    return out
