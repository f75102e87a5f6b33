"""Kinematics throughput: legs and both ratios of many poses, vectorised and per pose; the
numpy path against the code before the proofs (:mod:`hybrid_opt_bench.kinematics_baseline`)
and the compiled path (:func:`hybrid_opt.kinematics.legs_and_ratios`) against its target.

Times are CPU time of this thread (``time.thread_time``: one core, and less disturbed by other
processes on a shared machine than wall time), best of N, the two sides of a ratio taken in
alternation.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import numpy as np

__all__ = ["bench_kinematics", "best_of", "report_kinematics"]

#: targets: the numpy path at least as fast as the baseline; the compiled path in poses/s on
#: one core; the two paths' agreement (legs relative, ratios of their home value 1)
NUMPY_TARGET, COMPILED_TARGET, AGREEMENT_TARGET = 1.0, 5_000_000, 1e-12


def best_of(fn, repeats: int) -> float:
    """The shortest of ``repeats`` runs of ``fn()``, s."""
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def _cpu_best(fns: dict, repeats: int) -> dict[str, float]:
    """The shortest CPU time (s) of each of ``fns``, run in alternation ``repeats`` times."""
    best = dict.fromkeys(fns, np.inf)
    for _ in range(repeats):
        for name, fn in fns.items():
            t0 = time.thread_time()
            fn()
            best[name] = min(best[name], time.thread_time() - t0)
    return best


def _random_poses(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    poses = rng.uniform(-1, 1, (n, 6)) * np.array([40, 40, 40, 0.25, 0.25, 0.3])
    return poses, rng.uniform(0, 1, n)


def _verdict(value: float, target: float, at_least: bool, unit: str = "") -> str:
    ok = value >= target if at_least else value <= target
    shown = f"{target:,.0f}" if target >= 1000 else f"{target:g}"
    return f"{'met' if ok else 'NOT met'} (target {'>=' if at_least else '<='} {shown}{unit})"


def _baseline(robot):
    """The baseline's ``evaluate(poses, delta)``: legs and both ratios by the code before the
    proofs, on ``robot``'s geometry."""
    from hybrid_opt.kinematics import as_deltas
    from hybrid_opt_bench import kinematics_baseline as old

    geo = robot.geometry
    old_geo = old.Geometry(**{k: getattr(geo, k) for k in old.Geometry.__dataclass_fields__})

    def evaluate(poses, delta):
        out = old.evaluate_batch(old_geo, poses, as_deltas(delta, poses.shape[0]))
        return {
            "legs": out["legs"],
            "det_hex_ratio": out["det_hex"] / robot.det_hex_home,
            "det_tri_ratio": out["det_tri"] / robot.det_tri_home,
        }

    return evaluate


def _compiled_kernel(robot) -> tuple[object | None, float]:
    """The compiled kernel built in a fresh cache folder (the first-call cost, s), then
    loaded from the usual cache folder for the timings."""
    from hybrid_opt.kinematics import kernel_for

    saved = os.environ.get("HYBRID_OPT_CACHE")
    with tempfile.TemporaryDirectory(prefix="hybrid-opt-bench-") as folder:
        os.environ["HYBRID_OPT_CACHE"] = folder
        try:
            t0 = time.perf_counter()
            fresh = kernel_for(robot)
            first = time.perf_counter() - t0
        finally:
            if saved is None:
                os.environ.pop("HYBRID_OPT_CACHE", None)
            else:
                os.environ["HYBRID_OPT_CACHE"] = saved
    return (kernel_for(robot) if fresh is not None else None), first


def bench_kinematics(problems: Path, quick: bool = False) -> dict:
    """Legs + both ratios: numpy vectorised against a per-pose loop and against the code
    before the proofs; the compiled path's poses/s, first-call cost and agreement."""
    from hybrid_opt.kinematics import legs_and_ratios
    from hybrid_opt.problem._loading import load_robot

    robot = load_robot(problems / "robots" / "default.yaml")
    n = 20_000 if quick else 200_000
    poses, delta = _random_poses(n)
    t_vec = best_of(lambda: robot.evaluate(poses, delta), 3)
    n_loop = 500 if quick else 2_000

    def loop():
        for i in range(n_loop):
            robot.evaluate(poses[i], delta[i : i + 1])

    t_loop = best_of(loop, 1) * n / n_loop
    out = {
        "poses": n,
        "vectorised_s": t_vec,
        "vectorised_poses_per_s": n / t_vec,
        "loop_s_extrapolated": t_loop,
        "loop_poses_per_s": n / t_loop,
        "speedup": t_loop / t_vec,
        "target_poses_per_s": 1_000_000,
    }
    # the numpy path against the code before the proofs, same poses, in alternation
    n_cmp = 50_000 if quick else 200_000
    p_cmp, d_cmp = _random_poses(n_cmp, seed=1)
    old = _baseline(robot)
    t = _cpu_best(
        {"numpy": lambda: robot.evaluate(p_cmp, d_cmp), "before": lambda: old(p_cmp, d_cmp)},
        5 if quick else 15,
    )
    out.update(
        numpy_compare_poses=n_cmp,
        numpy_poses_per_s=n_cmp / t["numpy"],
        before_poses_per_s=n_cmp / t["before"],
        numpy_vs_before=t["before"] / t["numpy"],
    )
    # the compiled path: first call in an empty cache, throughput, agreement with numpy
    kernel, first = _compiled_kernel(robot)
    out.update(compiled=kernel is not None, compiled_first_call_s=first)
    if kernel is not None:
        n_c = 200_000 if quick else 1_000_000
        p_c, d_c = _random_poses(n_c, seed=2)
        t_c = _cpu_best({"c": lambda: legs_and_ratios(robot, p_c, d_c)}, 3 if quick else 7)["c"]
        fast = legs_and_ratios(robot, p_c, d_c)
        ref = robot.evaluate(p_c, d_c)
        legs_err = float(np.max(np.abs(fast["legs"] - ref["legs"]) / np.abs(ref["legs"])))
        ratio_err = max(
            float(np.max(np.abs(fast[k] - ref[k]) / np.maximum(np.abs(ref[k]), 1.0)))
            for k in ("det_hex_ratio", "det_tri_ratio")
        )
        out.update(
            compiled_poses=n_c,
            compiled_poses_per_s=n_c / t_c,
            compiled_vs_numpy=(n_c / t_c) / out["numpy_poses_per_s"],
            agreement=max(legs_err, ratio_err),
        )
    return out


def report_kinematics(r: dict) -> None:
    print(
        f"kinematics: {r['poses']} poses, legs + det_hex_ratio + det_tri_ratio: "
        f"vectorised {r['vectorised_s'] * 1e3:.1f} ms = {r['vectorised_poses_per_s']:,.0f} "
        f"poses/s; per-pose loop {r['loop_poses_per_s']:,.0f} poses/s; "
        f"ratio {r['speedup']:.0f}x (target >= {r['target_poses_per_s']:,} poses/s)"
    )
    print(
        f"kinematics, numpy path against the code before the proofs ({r['numpy_compare_poses']} "
        f"poses, CPU time): {r['numpy_poses_per_s']:,.0f} against "
        f"{r['before_poses_per_s']:,.0f} poses/s: {r['numpy_vs_before']:.3f}x the speed, "
        f"{_verdict(r['numpy_vs_before'], NUMPY_TARGET, True, 'x')}"
    )
    if not r["compiled"]:
        print("kinematics, compiled path: no kernel (no C compiler or compiling off): NOT met")
        return
    print(
        f"kinematics, compiled path ({r['compiled_poses']} poses, one core, CPU time): "
        f"{r['compiled_poses_per_s']:,.0f} poses/s ({r['compiled_vs_numpy']:.1f}x numpy), "
        f"{_verdict(r['compiled_poses_per_s'], COMPILED_TARGET, True, ' poses/s')}; first call "
        f"with an empty cache {r['compiled_first_call_s']:.2f} s"
    )
    print(
        f"kinematics, compiled against numpy: largest difference {r['agreement']:.1e} "
        f"(legs relative, ratios of their home value 1), "
        f"{_verdict(r['agreement'], AGREEMENT_TARGET, False)}"
    )
