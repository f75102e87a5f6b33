"""The problem suite of problems/ and the outcome each planner must reach on it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

import hybrid_opt as ho
from conftest import PROBLEMS
from hybrid_opt.cli import main
from hybrid_opt.output import read_path_csv

# file -> {method: status}
SUITE = {
    "nominal_ok.yaml": {"nominal": "certified", "greedy": "certified"},
    "paper.yaml": {"nominal": "not_certified", "greedy": "certified"},
    "detour.yaml": {"nominal": "not_certified", "greedy": "certified"},
    "greedy_fails.yaml": {"nominal": "not_certified", "greedy": "failed"},
    "yaw_infeasible.yaml": {"nominal": "infeasible", "greedy": "infeasible"},
    "start_out_of_stroke.yaml": {"nominal": "infeasible", "greedy": "infeasible"},
}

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


def recheck_csv(problem: ho.Problem, csv: dict, factor: int = 10) -> dict:
    """Re-check a path CSV without the planner: legs and ratios from its poses and Deltas,
    then the limits at the samples and, interpolating offsets and Deltas linearly, between
    them. Returns the worst figures found."""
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
    offsets = poses[:, :3] - nominal[:, :3]
    ud = np.linspace(0, 1, (len(u) - 1) * factor + 1)
    dense = ho.nominal_poses(problem.start, problem.goal, ud)
    dense[:, :3] += np.column_stack([np.interp(ud, u, offsets[:, k]) for k in range(3)])
    dd = np.column_stack([np.interp(ud, u, deltas[:, k]) for k in range(3)])
    evd = robot.evaluate(dense, dd)
    legs = np.vstack([ev["legs"], evd["legs"]])
    return {
        "min_stroke": float(np.min(np.minimum(legs - robot.leg_min, robot.leg_max - legs))),
        "min_hex": float(min(ev["det_hex_ratio"].min(), evd["det_hex_ratio"].min())),
        "min_tri": float(min(ev["det_tri_ratio"].min(), evd["det_tri_ratio"].min())),
        "max_offset": float(np.max(np.linalg.norm(offsets, axis=1))),
        "deltas": deltas,
    }
