"""Interactive speed: before/after figures, each as a ratio measured in this one run.

- compiled per-point kernels against CasADi's SX virtual machine (the same NLP, the same
  iterates), and the kernels' compile (cold cache) against their load (warm cache);
- the optimal planner's rounds: a subset of the samples as initial constraint points and
  warm-started rounds, against every sample and cold rounds;
- the leg derivatives of the timing stage, compiled against the SX virtual machine;
- whole processes: ``import hybrid_opt``, ``hybrid-opt check`` and ``hybrid-opt solve`` of
  the paper's example with plots and profiles, with a cold and a warm kernel cache.
"""

from __future__ import annotations

import contextlib
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

__all__ = ["bench_speed"]

#: the interactive-speed targets on a 2-core machine, warm cache (seconds)
TARGETS = {
    "plan_optimal paper": 0.08,
    "detour problems": 0.4,
    "fast objective paper": 0.6,
    "solve paper (process)": 2.5,
    "check paper (process)": 0.6,
}


@contextlib.contextmanager
def _env(**values):
    old = {k: os.environ.get(k) for k in values}
    os.environ.update({k: str(v) for k, v in values.items()})
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


@contextlib.contextmanager
def _rounds(subset: bool, warm: bool):
    from hybrid_opt.planners import _optimal as optimal

    old = optimal.SUBSET_STRIDE, optimal.WARM_ROUNDS
    optimal.SUBSET_STRIDE = old[0] if subset else 1
    optimal.WARM_ROUNDS = warm
    try:
        yield
    finally:
        optimal.SUBSET_STRIDE, optimal.WARM_ROUNDS = old


def _best(fn, repeat: int):
    """The fastest of ``repeat`` calls (after one that builds what is cached): (s, result)."""
    fn()
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        res = fn()
        elapsed = time.perf_counter() - t0
        if elapsed < best:
            best, out = elapsed, res
    return best, out


def _plan(problem, objective=None):
    from hybrid_opt.planners._optimal import plan_optimal

    return plan_optimal(problem, objective)


def _verdict(name: str, value: float) -> str:
    target = TARGETS[name]
    met = "met" if value <= target else "NOT met"
    return f"target <= {target:g} s: {met} ({value / target:.2f} of it)"


def bench_speed(problems: Path, quick: bool = False) -> dict:
    """Print and return the figures (see the module docstring)."""
    from hybrid_opt.planners._optimal_nlp import clear_cache
    from hybrid_opt.problem._loading import load_problem

    repeat = 2 if quick else 5
    paper = load_problem(problems / "paper.yaml")
    out: dict = {}

    # 1. compiled kernels against the SX virtual machine (the cache as it is)
    print(f"interactive speed, before/after in one run (best of {repeat}; seconds):")
    for objective in ("smooth", "fast"):
        times = {}
        for mode in ("0", "1"):
            with _env(HYBRID_OPT_COMPILE=mode):
                clear_cache()
                times[mode] = _best(lambda o=objective: _plan(paper, o), repeat)
        (t_sx, r_sx), (t_c, r_c) = times["0"], times["1"]
        ipopt = [sum(x.solve_time_s for x in r.info.rounds) for r in (r_sx, r_c)]
        same = r_sx.info.iterations == r_c.info.iterations and np.allclose(
            r_sx.info.c_off, r_c.info.c_off, atol=1e-9
        )
        name = "plan_optimal paper" if objective == "smooth" else "fast objective paper"
        out[f"compiled_{objective}"] = {"sx_s": t_sx, "compiled_s": t_c, "same_iterates": same}
        print(
            f"  plan_optimal paper, {objective}: SX VM {t_sx:.3f} s (IPOPT {ipopt[0]:.3f}) -> "
            f"compiled {t_c:.3f} s (IPOPT {ipopt[1]:.3f}) = x{t_sx / t_c:.2f} "
            f"(IPOPT x{ipopt[0] / ipopt[1]:.2f}); {r_c.info.iterations} iterations, "
            f"same iterates: {same}; {_verdict(name, t_c)}"
        )
    clear_cache()

    # 2. rounds: subset + warm against every sample + cold, on the problems with rounds
    names = ["paper.yaml", "detour.yaml", "greedy_fails.yaml", "narrow_goal.yaml"]
    for fname in names[:2] if quick else names:
        pb = load_problem(problems / fname)
        row = {}
        for label, subset, warm in (("before", False, False), ("after", True, True)):
            with _rounds(subset, warm):
                clear_cache()
                row[label] = _best(lambda p=pb: _plan(p), repeat)
        (t0, r0), (t1, r1) = row["before"], row["after"]
        it0 = "+".join(str(x.iterations) for x in r0.info.rounds)
        it1 = "+".join(str(x.iterations) for x in r1.info.rounds)
        out[f"rounds_{fname}"] = {"before_s": t0, "after_s": t1}
        verdict = ""
        if fname in ("detour.yaml", "greedy_fails.yaml", "narrow_goal.yaml"):
            verdict = "; " + _verdict("detour problems", t1)
        print(
            f"  {fname}: every sample, cold rounds {t0:.3f} s ({it0} it, {r0.status}) -> "
            f"subset, warm rounds {t1:.3f} s ({it1} it on "
            f"{'/'.join(str(x.points) for x in r1.info.rounds)} points, {r1.status}) = "
            f"x{t0 / t1:.2f}; stroke margin {r0.certificate.min_stroke_margin:.3f} -> "
            f"{r1.certificate.min_stroke_margin:.3f} mm{verdict}"
        )
    clear_cache()

    # 3. the timing stage's leg derivatives: compiled against the SX virtual machine
    robot = paper.robot
    rng = np.random.default_rng(0)
    q = np.zeros((20000, 9))
    q[:, :6] = rng.normal(size=(20000, 6)) * [5, 5, 5, 0.02, 0.02, 0.02]
    q[:, 6:] = 0.5
    sx = robot.casadi_leg_derivatives
    fast = robot._leg_derivatives_batch
    t_sx, _ = _best(lambda: sx(q.T, q.T, q.T), repeat)
    if fast is None:
        print("  leg derivatives: no compiled batch kernel (compiling is off): not timed")
    else:
        t_c, _ = _best(lambda: fast(q, q, q), repeat)
        out["leg_derivatives"] = {"sx_s": t_sx, "compiled_s": t_c}
        print(
            f"  leg derivatives, 20,000 points: SX VM {t_sx * 1e3:.1f} ms -> "
            f"compiled batch loop {t_c * 1e3:.1f} ms = x{t_sx / t_c:.2f}"
        )
    # 3b. the timing stage on the paper's optimal path: the local correction against the
    # uniform stretch it replaced (LOCAL_ROUNDS = 0 falls back to it at once; judged by the
    # new, finer dense check, which finds larger overshoots than the old one), and the leg
    # derivatives compiled against the SX virtual machine (a fresh robot for each)
    from hybrid_opt.planners._optimal import plan_optimal
    from hybrid_opt.timing import _law
    from hybrid_opt.timing import _time_optimal as timing

    rows = {}
    for label, compile_mode, local in (
        ("SX VM, uniform stretch", "0", 0),
        ("compiled, local correction", "1", _law.LOCAL_ROUNDS),
    ):
        with _env(HYBRID_OPT_COMPILE=compile_mode):
            pb = load_problem(problems / "paper.yaml")
            path = plan_optimal(pb).path
            old_rounds = _law.LOCAL_ROUNDS
            _law.LOCAL_ROUNDS = local
            try:
                rows[label] = _best(lambda p=pb, q=path: timing.time_optimal_profile(p, q), repeat)
            finally:
                _law.LOCAL_ROUNDS = old_rounds
    (t0, p0), (t1, p1) = rows.values()
    out["timing"] = {"before_s": t0, "after_s": t1, "before_duration_s": p0.duration_s}
    out["timing"].update(after_duration_s=p1.duration_s)
    print(
        f"  time_optimal_profile, paper's optimal path: SX VM + uniform stretch (under the "
        f"new dense check) {t0:.3f} s, "
        f"{p0.duration_s:.4f} s long ({p0.time_correction}) -> compiled + local correction "
        f"{t1:.3f} s = x{t0 / t1:.2f}, {p1.duration_s:.4f} s long ({p1.time_correction}, "
        f"{p1.corrected_intervals} intervals) = x{p1.duration_s / p0.duration_s:.4f}; "
        f"TOPP-RA's own law {p1.duration_toppra_s:.4f} s; {p1.evaluated_points} leg-derivative "
        "points"
    )
    out["topp"] = _bench_topp(pb, path, timing, repeat, quick)
    if quick:
        return out

    # 4. whole processes
    paper_file = str(problems / "paper.yaml")

    def process(*args: str, env=None) -> float:
        return _timed_process(*args, env=env)[0]

    def best_process(*args, env=None, n=repeat):
        return min(process(*args, env=env) for _ in range(n))

    t_import = best_process("-c", "import hybrid_opt")
    t_check = best_process("-m", "hybrid_opt.cli", "check", paper_file)
    print(
        f"  process: import hybrid_opt {t_import:.2f} s; check paper {t_check:.2f} s "
        f"({_verdict('check paper (process)', t_check)})"
    )
    with tempfile.TemporaryDirectory() as tmp:
        cold_env = {**os.environ, "HYBRID_OPT_CACHE": str(Path(tmp) / "cache")}
        solve = ("-m", "hybrid_opt.cli", "solve", paper_file, "--out", str(Path(tmp) / "o"))
        t_cold = process(*solve, env=cold_env)  # compiles the kernels into the empty cache
        t_warm = best_process(*solve, env=cold_env)
        t_sx = best_process(*solve, env={**os.environ, "HYBRID_OPT_COMPILE": "0"})
        # one process against forked children, in turn (the machine's speed drifts)
        one_env = {**cold_env, "HYBRID_OPT_PARALLEL": "0"}
        pairs = [
            (_timed_process(*solve, env=one_env), _timed_process(*solve, env=cold_env))
            for _ in range(repeat)
        ]
    ones, forks = np.array([a for a, _ in pairs]), np.array([b for _, b in pairs])
    (w1, c1), (w2, c2) = np.median(ones, axis=0), np.median(forks, axis=0)
    ratio = float(np.median([b[0] / a[0] for a, b in pairs]))
    out["process"] = {"import_s": t_import, "check_s": t_check, "solve_cold_s": t_cold}
    out["process"].update(solve_warm_s=t_warm, solve_sx_s=t_sx)
    out["process"].update(
        solve_one_process_wall_s=float(w1),
        solve_one_process_cpu_s=float(c1),
        solve_forked_wall_s=float(w2),
        solve_forked_cpu_s=float(c2),
        solve_forked_over_one=ratio,
    )
    print(
        f"  process: solve paper (plots, profiles): cold cache {t_cold:.2f} s, warm cache "
        f"{t_warm:.2f} s (x{t_cold / t_warm:.2f} faster), SX VM {t_sx:.2f} s "
        f"(x{t_sx / t_warm:.2f}); {_verdict('solve paper (process)', t_warm)}"
    )
    print(
        f"  process: solve paper, one process (HYBRID_OPT_PARALLEL=0) {w1:.2f} s wall, "
        f"{c1:.2f} s CPU -> forked children {w2:.2f} s wall, {c2:.2f} s CPU (medians of "
        f"{len(pairs)} pairs in turn; wall x{ratio:.2f} pair by pair)"
    )
    return out


def _timed_process(*args: str, env=None, check: bool = False) -> tuple[float, float]:
    """A Python process with ``args``: (wall s, CPU s of it and every child it waited for)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, *args], check=check, capture_output=True, env=env)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime


def _bench_topp(problem, path, timing, repeat: int, quick: bool) -> dict:
    """TOPP-RA: :mod:`hybrid_opt.timing._topp` against toppra on the same grid, limits and ds/dt cap
    (toppra is a dev dependency: skipped without it), and what importing each costs a
    fresh process (CPU s, best of ``repeat``)."""
    from hybrid_opt.timing._law import _time_law
    from hybrid_opt.timing._topp import topp_ra

    grid = np.linspace(0.0, 1.0, timing.default_grid_points(len(path.u)))
    _, dl, ddl = problem.robot.leg_derivatives(*path.derivatives(grid))
    cap = 20.0
    t_ours, res = _best(lambda: topp_ra(grid, dl, ddl, problem.v_max, problem.a_max, cap), repeat)
    d_ours = float(_time_law(grid, res.sd)[0][-1])
    out = {"ours_s": t_ours, "ours_duration_s": d_ours}
    try:
        import toppra  # noqa: F401  (a dev dependency: is it here?)
    except ImportError:
        print(
            "  TOPP-RA: toppra not installed (a dev dependency): hybrid_opt.timing._topp alone "
            f"{t_ours * 1e3:.1f} ms, {d_ours:.4f} s"
        )
        return out
    from hybrid_opt.testing import toppra_reference

    def theirs():
        return toppra_reference(problem, path, grid, cap)[0]

    t_theirs, sd = _best(theirs, repeat)
    d_theirs = float(_time_law(grid, np.asarray(sd))[0][-1])
    out.update(toppra_s=t_theirs, toppra_duration_s=d_theirs)
    line = (
        f"  TOPP-RA, paper's optimal path, {len(grid)} grid points: toppra {t_theirs * 1e3:.1f} ms "
        f"-> hybrid_opt.timing._topp {t_ours * 1e3:.1f} ms = x{t_theirs / t_ours:.2f}; durations "
        f"{d_theirs:.6f} / {d_ours:.6f} s (x{d_ours / d_theirs:.7f})"
    )
    if not quick:
        costs = {}
        for name, code in (
            ("toppra", "import toppra.algorithm, toppra.constraint"),
            ("topp", "import hybrid_opt.timing._time_optimal, hybrid_opt.timing._topp"),
        ):
            costs[name] = min(_timed_process("-c", code, check=True)[1] for _ in range(repeat))
        out.update(import_toppra_cpu_s=costs["toppra"], import_topp_cpu_s=costs["topp"])
        line += (
            f"; a fresh process importing toppra {costs['toppra']:.2f} s CPU -> the timing "
            f"stage with hybrid_opt.timing._topp {costs['topp']:.2f} s"
        )
    print(line)
    return out
