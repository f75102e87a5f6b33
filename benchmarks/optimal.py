"""The optimal planner's solve time on the paper's example, 101 to 801 samples."""

from __future__ import annotations

import time
from pathlib import Path

__all__ = ["bench_optimal"]


def bench_optimal(problems: Path, quick: bool = False) -> list[dict]:
    """Solve time of the paper's example at 101..801 samples, the NLP built once per size.

    Reports, per size: the build time, the best of three plans (IPOPT + certification) with
    the NLP reused, IPOPT's iterations, and the time per iteration; the growth of both with
    the number of samples, as ratios to 101 samples measured in this one run.
    """
    from hybrid_opt.planners._optimal import plan_optimal
    from hybrid_opt.planners._optimal_nlp import clear_cache
    from hybrid_opt.problem._loading import load_problem

    base = load_problem(problems / "paper.yaml")
    rows = []
    sizes = (101, 201) if quick else (101, 201, 401, 801)
    for n in sizes:
        pb = base.replace(samples=n)
        clear_cache()
        first = plan_optimal(pb)  # builds the NLP
        best = None
        for _ in range(1 if quick else 3):
            t0 = time.perf_counter()
            r = plan_optimal(pb)  # reuses it
            elapsed = time.perf_counter() - t0
            if best is None or elapsed < best[0]:
                best = (elapsed, r)
        elapsed, r = best
        ipopt = sum(x.solve_time_s for x in r.info.rounds)
        rows.append(
            {
                "samples": n,
                "build_s": first.info.rounds[0].build_time_s,
                "plan_s": elapsed,
                "ipopt_s": ipopt,
                "iterations": r.info.iterations,
                "per_iteration_s": ipopt / max(r.info.iterations, 1),
                "rounds": len(r.info.rounds),
                "certified": r.certified,
            }
        )
    t0, it0 = rows[0]["plan_s"], rows[0]["per_iteration_s"]
    print("optimal planner, paper's example (NLP built once per size, then reused):")
    for row in rows:
        k = row["samples"] / rows[0]["samples"]
        print(
            f"  {row['samples']:4d} samples: build {row['build_s']:.3f} s; plan "
            f"{row['plan_s']:.3f} s = x{row['plan_s'] / t0:.2f} (IPOPT {row['ipopt_s']:.3f} s, "
            f"{row['iterations']} it, {row['per_iteration_s'] * 1e3:.1f} ms/it = "
            f"x{row['per_iteration_s'] / it0:.2f}) for x{k:.2f} samples; certified "
            f"{row['certified']} in {row['rounds']} round(s)"
        )
    return rows
