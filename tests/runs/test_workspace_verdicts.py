"""A workspace map's verdicts against an exhaustive fine scan of Delta: a pose proven
``infeasible`` has no admissible Delta on a scan 100 times finer than the map's grid, every
``feasible`` pose's witness is admissible, every listed Delta interval is admissible, and a
window narrower than the grid step is found (loads, joints and clearance included)."""

from __future__ import annotations

import csv

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import hybrid_opt as ho
from conftest import PROBLEMS
from hybrid_opt.certify import delta_admissible_set
from hybrid_opt.certify._pose_batch import delta_sets_batch
from hybrid_opt.runs._workspace import run_workspace

AXES = ("x", "y", "z", "alpha", "beta", "gamma")
FINE = np.linspace(0.0, 1.0, 2001)  # 100 times finer than the map's 21 values
#: problems with the plain condition, with forces under a payload, with joints and clearance
MAPS = {
    "paper.yaml": (["x=-150:150:9", "y=-150:150:7", "z=90:130:5"], "0.05,0,0.1"),
    "payload.yaml": (["x=-120:120:7", "y=-120:120:7", "z=0:120:5"], "0.08,-0.2,-0.13"),
    "joint_limits.yaml": (["x=-120:120:7", "y=-120:120:7", "z=0:120:5"], "0.35,0.25,0"),
}


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _pose(row) -> np.ndarray:
    return np.array([float(row[a]) for a in AXES])


def _ok(problem, pose, deltas) -> np.ndarray:
    deltas = np.asarray(deltas, dtype=float)
    return ho.check_poses(problem, np.repeat(pose[None], len(deltas), axis=0), deltas).ok


def _intervals(text: str) -> list[tuple[float, float]]:
    return [tuple(map(float, part.split(":"))) for part in text.split(";") if part]


@pytest.mark.parametrize("name", list(MAPS))
def test_verdicts_agree_with_a_fine_scan(tmp_path, name):
    problem = ho.load_problem(PROBLEMS / name)
    grid, orientation = MAPS[name]
    res = run_workspace(
        PROBLEMS / name, grid, tmp_path, orientation=orientation, workers=0, plots=False
    )
    rows = _rows(tmp_path / "workspace.csv")
    assert len(rows) == res.poses >= 245
    counts = {"feasible": 0, "infeasible": 0, "undecided": 0}
    between = 0
    for row in rows:
        pose, verdict = _pose(row), row["verdict"]
        counts[verdict] += 1
        fine = _ok(problem, pose, FINE)
        if verdict == "infeasible":
            assert not fine.any(), row  # proven for every Delta: none on the fine scan
            assert row["delta_witness"] == "" and row["delta_intervals"] == ""
        elif verdict == "feasible":
            assert _ok(problem, pose, [float(row["delta_witness"])])[0], row
            between += row["feasible"] == "0"
        else:
            assert row["delta_witness"] == ""
        if row["feasible"] == "1":  # the grid's verdict is kept, its witness the best value
            assert verdict == "feasible" and row["delta_witness"] == row["delta_best"]
        for lo, hi in _intervals(row["delta_intervals"]):  # proven: admissible throughout
            assert 0.0 <= lo <= hi <= 1.0
            assert _ok(problem, pose, np.linspace(lo, hi, 9)).all(), (row, lo, hi)
        if verdict == "feasible" and row["feasible"] == "0":  # the window is listed
            w = float(row["delta_witness"])
            assert any(lo <= w <= hi for lo, hi in _intervals(row["delta_intervals"])), row
    assert counts["undecided"] <= 0.005 * len(rows)
    assert counts["infeasible"] > 50 and counts["feasible"] > 50
    assert between >= 1  # each of these maps has poses whose window lies between grid values
    assert res.proven_feasible == counts["feasible"] and res.undecided == counts["undecided"]


def test_a_window_narrower_than_the_grid_step_is_found(tmp_path):
    # a pose near the workspace's edge whose proven admissible scalar Deltas are one interval
    # inside (0, 1); the map's Delta bounds are then set around it so that the grid's two
    # values lie outside the window, one grid step 1.8 times the window's width
    problem = ho.load_problem(PROBLEMS / "paper.yaml")
    robot = problem.robot
    pose = np.array([-150.0, 0.0, 120.0, 0.0, 0.0, 0.0])
    dset = delta_admissible_set(
        robot,
        pose,
        lo_legs=robot.leg_min,
        hi_legs=robot.leg_max,
        eps_hex=0.1,
        eps_tri=0.1,
    )
    assert len(dset.admissible) == 1
    a, b = (float(v) for v in dset.admissible[0, 0])
    assert 0.0 < a < b < 1.0
    pad = 0.4 * (b - a)
    lo, hi = a - pad, b + pad
    assert not _ok(problem, pose, [lo, hi]).any()  # the grid misses the window
    text = (
        (PROBLEMS / "paper.yaml")
        .read_text()
        .replace("delta_bounds: [0, 1]", f"delta_bounds: [{lo!r}, {hi!r}]")
    )
    text = text.replace("robot: robots/default.yaml", f"robot: {PROBLEMS / 'robots/default.yaml'}")
    text = text.replace("delta: 0.5", f"delta: {0.5 * (a + b)!r}")
    src = tmp_path / "window.yaml"
    src.write_text(text)
    grid = [f"{k}={v:g}" for k, v in zip(AXES[:3], pose[:3], strict=True)]
    res = run_workspace(src, grid, tmp_path / "map", n_deltas=2, workers=0, plots=False)
    (row,) = _rows(tmp_path / "map" / "workspace.csv")
    assert row["feasible"] == "0" and res.feasible == 0  # the sampled map: infeasible
    assert row["verdict"] == "feasible" and res.proven_feasible == 1
    w = float(row["delta_witness"])
    assert a <= w <= b and _ok(problem, pose, [w])[0]
    (iv,) = _intervals(row["delta_intervals"])
    assert a <= iv[0] < iv[1] <= b  # inside the proven window, rounded inward
    assert iv[1] - iv[0] > 0.5 * (b - a)  # and most of it


def test_a_pose_without_a_window_is_proven_infeasible_not_left_open(tmp_path):
    # the same robot far outside its strokes: the leg pre-test proves it at once
    res = run_workspace(PROBLEMS / "paper.yaml", ["x=400", "z=-80"], tmp_path, workers=0)
    (row,) = _rows(tmp_path / "workspace.csv")
    assert row["verdict"] == "infeasible" and res.undecided == 0


@settings(max_examples=12, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.floats(-160, 160),
            st.floats(-160, 160),
            st.floats(-30, 150),
            st.floats(-0.3, 0.3),
            st.floats(-0.3, 0.3),
            st.floats(-0.3, 0.3),
        ),
        min_size=1,
        max_size=6,
    )
)
def test_the_batched_proof_agrees_with_a_fine_scan_and_the_one_pose_proof(poses):
    problem = ho.load_problem(PROBLEMS / "paper.yaml")
    robot = problem.robot
    lim = {
        "lo_legs": robot.leg_min,
        "hi_legs": robot.leg_max,
        "eps_hex": 0.1,
        "eps_tri": 0.1,
    }
    arr = np.array(poses, dtype=float)
    sets = delta_sets_batch(robot, arr, **lim, max_boxes=4096, parts=(4, 16))
    assert np.all(sets.feasible | sets.infeasible | sets.undecided_poses)
    assert not np.any(sets.feasible & sets.infeasible)
    for i, pose in enumerate(arr):
        fine = _ok(problem, pose, FINE)
        if sets.infeasible[i]:
            assert not fine.any()
        if fine.any():
            assert not sets.infeasible[i]
        for box in sets.admissible[sets.admissible_pose == i]:
            assert _ok(problem, pose, np.linspace(box[0, 0], box[0, 1], 5)).all()
        one = delta_admissible_set(robot, pose, **lim)
        # both are proofs: they can differ only where one of them is left undecided
        assert not (one.proven_empty and sets.feasible[i])
        assert not (one.feasible and sets.infeasible[i])


def test_start_boxes_alone_prove_no_pose_infeasible():
    """Poses searched only within start boxes that are all inadmissible are not proven
    infeasible: the rest of delta_bounds was not searched."""
    from hybrid_opt.certify import delta_sets_batch
    from hybrid_opt.problem import load_robot

    robot = load_robot(PROBLEMS / "robots" / "default.yaml")
    poses = np.zeros((2, 6))
    lo = robot.leg_min + 40.0  # a stroke margin no Delta meets at home
    kw = dict(lo_legs=lo, hi_legs=robot.leg_max, eps_hex=0.1, eps_tri=0.1)
    whole = delta_sets_batch(robot, poses, **kw)
    assert whole.infeasible.all()  # proven over the whole bounds
    start = (np.array([[0.2], [0.4]]), np.array([[0.3], [0.5]]), np.array([0, 1]))
    part = delta_sets_batch(robot, poses, **kw, start=start)
    assert not part.feasible.any() and not part.infeasible.any()


@pytest.mark.parametrize("n_deltas", [21, 1001])
def test_a_fine_delta_grid_keeps_its_proven_interval(tmp_path, n_deltas):
    """Home, every Delta admissible: the proven interval is the whole of delta_bounds on a
    coarse grid and on a fine one (a long run is many pieces; the budget is per piece)."""
    from hybrid_opt.runs import run_workspace

    run_workspace(PROBLEMS / "robots" / "default.yaml", ["x=0", "y=0", "z=0"],
                  tmp_path / "m", n_deltas=n_deltas, workers=0, plots=False)  # fmt: skip
    rows = list(csv.DictReader((tmp_path / "m" / "workspace.csv").open()))
    assert len(rows) == 1 and rows[0]["verdict"] == "feasible"
    assert rows[0]["delta_intervals"] == "0:1"
