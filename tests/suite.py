"""The problem suite of problems/ and the outcome each planner must reach on it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import yaml

import hybrid_opt as ho
from conftest import PROBLEMS
from hybrid_opt.cli import main
from hybrid_opt.output import read_path_csv

# file -> {method: status}, from tests/suite.yaml
SUITE: dict[str, dict[str, str]] = yaml.safe_load(
    (Path(__file__).resolve().parent / "suite.yaml").read_text()
)

POSE = ("x", "y", "z", "alpha", "beta", "gamma")
DELTA = ("delta_z", "delta_alpha", "delta_beta")


def solve(tmp_path: Path, name: str, method: str) -> tuple[int, dict, dict]:
    out = tmp_path / f"{Path(name).stem}-{method}"
    rc = main(
        [
            "solve",
            str(PROBLEMS / name),
            "--method",
            method,
            "--out",
            str(out),
            "--no-plots",
            "--no-timing",
        ]
    )
    summary = json.loads((out / "summary.json").read_text())["results"][method]
    return rc, summary, read_path_csv(out / f"{method}_path.csv")


def recheck_csv(problem: ho.Problem, csv: dict, factor: int = 10, between=None) -> dict:
    """Re-check a path CSV without the planner: legs and ratios from its poses and Deltas,
    then the limits at the samples and between them: ``between(u) -> (offsets, deltas)``
    (default: linear interpolation of the CSV's offsets and Deltas, the greedy path's
    definition). Returns the worst figures found."""
    robot = problem.robot
    u = csv["u"]
    poses = np.column_stack([csv[k] for k in POSE])
    deltas = np.column_stack([csv[k] for k in DELTA])
    ev = robot.evaluate(poses, deltas)
    np.testing.assert_allclose(
        ev["legs"], np.column_stack([csv[f"l{i}"] for i in range(1, 10)]), rtol=1e-10
    )
    np.testing.assert_allclose(ev["det_hex_ratio"], csv["det_hex_ratio"], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(ev["det_tri_ratio"], csv["det_tri_ratio"], rtol=1e-9, atol=1e-12)
    nominal = ho.nominal_poses(problem.start, problem.goal, u)
    np.testing.assert_allclose(poses[:, 3:], nominal[:, 3:], atol=1e-12)  # orientation nominal
    np.testing.assert_allclose(poses[0], problem.start, atol=1e-9)  # the start and goal kept
    np.testing.assert_allclose(poses[-1], problem.goal, atol=1e-9)
    offsets = poses[:, :3] - nominal[:, :3]
    ud = np.linspace(0, 1, (len(u) - 1) * factor + 1)
    dense = ho.nominal_poses(problem.start, problem.goal, ud)
    if between is None:
        dense[:, :3] += np.column_stack([np.interp(ud, u, offsets[:, k]) for k in range(3)])
        dd = np.column_stack([np.interp(ud, u, deltas[:, k]) for k in range(3)])
    else:
        off_d, dd = between(ud)
        dense[:, :3] += off_d
        # the curve must pass through the CSV's samples
        off_s, d_s = between(u)
        np.testing.assert_allclose(off_s, offsets, atol=1e-9)
        np.testing.assert_allclose(d_s, deltas, atol=1e-12)
    evd = robot.evaluate(dense, dd)
    legs = np.vstack([ev["legs"], evd["legs"]])
    return {
        "min_stroke": float(np.min(np.minimum(legs - robot.leg_min, robot.leg_max - legs))),
        "min_hex": float(min(ev["det_hex_ratio"].min(), evd["det_hex_ratio"].min())),
        "min_tri": float(min(ev["det_tri_ratio"].min(), evd["det_tri_ratio"].min())),
        "max_offset": float(
            np.max(
                np.linalg.norm(
                    dense[:, :3] - ho.nominal_poses(problem.start, problem.goal, ud)[:, :3], axis=1
                )
            )
        ),
        "deltas": deltas,
    }


def spline_between(summary: dict):
    """Rebuild the optimal planner's curve from the control points in its summary, with
    scipy's B-splines and the documented knots (clamped, uniform, cubic) and bump
    ``256 u^4 (1 - u)^4``: independent of the planner's own evaluation."""
    from scipy.interpolate import BSpline

    c_delta = np.asarray(summary["c_delta"], dtype=float)
    c_off = np.asarray(summary["c_off"], dtype=float)

    def knots(n):
        return np.r_[0.0, 0.0, 0.0, np.linspace(0, 1, n - 2), 1.0, 1.0, 1.0]

    sd = BSpline(knots(len(c_delta)), c_delta, 3)
    so = BSpline(knots(len(c_off)), c_off, 3)

    def between(u):
        d = sd(u)
        d = d if d.shape[1] == 3 else np.repeat(d, 3, axis=1)
        return (256 * (u * (1 - u)) ** 4)[:, None] * so(u), d

    return between
