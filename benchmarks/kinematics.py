"""Kinematics throughput: legs and both ratios of many poses, vectorised and per pose."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

__all__ = ["bench_kinematics", "best_of", "report_kinematics"]


def best_of(fn, repeats: int) -> float:
    """The shortest of ``repeats`` runs of ``fn()``, s."""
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


def bench_kinematics(problems: Path, quick: bool = False) -> dict:
    """Legs + both ratios for 200,000 poses, vectorised vs a plain per-pose loop."""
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
    return {
        "poses": n,
        "vectorised_s": t_vec,
        "vectorised_poses_per_s": n / t_vec,
        "loop_s_extrapolated": t_loop,
        "loop_poses_per_s": n / t_loop,
        "speedup": t_loop / t_vec,
        "target_poses_per_s": 1_000_000,
    }


def report_kinematics(r: dict) -> None:
    print(
        f"kinematics: {r['poses']} poses, legs + det_hex_ratio + det_tri_ratio: "
        f"vectorised {r['vectorised_s'] * 1e3:.1f} ms = {r['vectorised_poses_per_s']:,.0f} "
        f"poses/s; per-pose loop {r['loop_poses_per_s']:,.0f} poses/s; "
        f"ratio {r['speedup']:.0f}x (target >= {r['target_poses_per_s']:,} poses/s)"
    )
