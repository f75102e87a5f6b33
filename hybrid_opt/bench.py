"""Benchmarks of the issues' speed targets (``hybrid-opt bench``); not tests.

Figures are reported as ratios measured in one run, with the absolute numbers beside them:
the machine is shared and noisy.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np

PROBLEMS = Path(__file__).resolve().parent.parent / "problems"


def _best_of(fn, repeats: int) -> float:
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def _random_poses(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    poses = rng.uniform(-1, 1, (n, 6)) * np.array([40, 40, 40, 0.25, 0.25, 0.3])
    return poses, rng.uniform(0, 1, n)


def bench_kinematics(quick: bool = False) -> dict:
    """Legs + both ratios for 200,000 poses, vectorised vs a plain per-pose loop."""
    from hybrid_opt.problem import load_robot

    robot = load_robot(PROBLEMS / "robots" / "default.yaml")
    n = 20_000 if quick else 200_000
    poses, delta = _random_poses(n)
    t_vec = _best_of(lambda: robot.evaluate(poses, delta), 3)
    n_loop = 500 if quick else 2_000

    def loop():
        for i in range(n_loop):
            robot.evaluate(poses[i], delta[i : i + 1])

    t_loop = _best_of(loop, 1) * n / n_loop
    return {
        "poses": n,
        "vectorised_s": t_vec,
        "vectorised_poses_per_s": n / t_vec,
        "loop_s_extrapolated": t_loop,
        "loop_poses_per_s": n / t_loop,
        "speedup": t_loop / t_vec,
        "target_poses_per_s": 1_000_000,
    }


def run_bench(args) -> int:
    which = args.which
    threads = os.environ.get("OMP_NUM_THREADS", "unset")
    print(f"(OMP_NUM_THREADS={threads}; run with OMP_NUM_THREADS=1 for one core)")
    if which in ("kinematics", "all"):
        r = bench_kinematics(args.quick)
        print(
            f"kinematics: {r['poses']} poses, legs + det_hex_ratio + det_tri_ratio: "
            f"vectorised {r['vectorised_s'] * 1e3:.1f} ms = {r['vectorised_poses_per_s']:,.0f} "
            f"poses/s; per-pose loop {r['loop_poses_per_s']:,.0f} poses/s; "
            f"ratio {r['speedup']:.0f}x (target >= {r['target_poses_per_s']:,} poses/s)"
        )
    if which in ("optimal", "all"):
        from hybrid_opt.planners.optimal import bench_optimal

        bench_optimal(args.quick)
    if which in ("timing", "all"):
        from hybrid_opt.timing import bench_timing

        bench_timing(args.quick)
    return 0
