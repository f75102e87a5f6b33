"""hybrid-opt workspace with joint limits and leg clearance: the map keeps only the poses
with a grid Delta that :func:`hybrid_opt.check_poses` accepts (joints and pairs included),
reports the full evaluation's best Delta and margin although the joint angles and pair
distances are evaluated lazily, and records the limits in workspace.json only when given."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

import hybrid_opt as ho
import hybrid_opt.runs._workspace_eval as kernel
from conftest import PROBLEMS
from hybrid_opt.runs._workspace import run_workspace

GRID = ["x=-150:150:7", "y=-120:120:5", "z=-20:140:5"]
ORIENTATION = "0.05,0,0.1"
LEGS = "legs: {min: 226.11, max: 326.11}"
AXES = ("x", "y", "z", "alpha", "beta", "gamma")
PLAIN_KEYS = {"det_hex_ratio", "det_tri_ratio", "stroke_mm", "delta_bounds"}


def _robot(folder, name, *, joints=None, diameter=None):
    """The default robot with joint limits (a ``joints:`` mapping) and a leg diameter (mm)
    added where given, as folder/robots/<name>.yaml."""
    text = (PROBLEMS / "robots" / "default.yaml").read_text()
    assert LEGS in text
    if diameter is not None:
        text = text.replace(LEGS, f"legs: {{min: 226.11, max: 326.11, diameter: {diameter:g}}}")
    if joints is not None:
        text += f"joints: {joints}\n"
    path = folder / "robots" / f"{name}.yaml"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def _problem(folder, name, robot, clearance):
    """problems/paper.yaml on ``robot`` with ``margins.clearance`` (mm)."""
    text = (PROBLEMS / "paper.yaml").read_text()
    margins = "margins: {det_hex_ratio: 0.1, det_tri_ratio: 0.1, stroke: 0}"
    assert margins in text and "robot: robots/default.yaml" in text
    text = text.replace(margins, f"margins: {{stroke: 0, clearance: {clearance:g}}}")
    path = folder / f"{name}.yaml"
    path.write_text(text.replace("robot: robots/default.yaml", f"robot: {robot}"))
    return path


def _map(source, out, **kw):
    kw.setdefault("orientation", ORIENTATION)
    res = run_workspace(source, GRID, out, workers=0, plots=False, **kw)
    meta = json.loads((out / "workspace.json").read_text())
    with open(out / "workspace.csv", newline="") as f:
        return res, list(csv.DictReader(f)), meta


def test_joint_limits_and_clearance_each_remove_poses(tmp_path):
    plain, _, _ = _map(PROBLEMS / "robots" / "default.yaml", tmp_path / "plain")
    joints = _robot(tmp_path, "j", joints="{max_angle_deg: 30}")
    legs = _robot(tmp_path, "d", diameter=48)
    both = _robot(tmp_path, "jd", joints="{max_angle_deg: 30}", diameter=48)
    j, _, _ = _map(joints, tmp_path / "j")
    d, _, _ = _map(legs, tmp_path / "d")
    jd, rows, _ = _map(both, tmp_path / "jd")
    assert 0 < j.feasible < plain.feasible
    assert 0 < d.feasible < plain.feasible
    assert jd.feasible <= min(j.feasible, d.feasible)
    assert jd.feasible == sum(int(r["feasible"]) for r in rows)


def test_every_pose_agrees_with_check_poses(tmp_path):
    """Every row of a problem's map (joint limits per set, a diameter and a clearance
    margin) against check_poses at every grid Delta: feasible exactly when some Delta is
    admissible, proven intervals inside the sampled runs, and the best margin the full
    evaluation's (the largest over the admissible Deltas, or for an infeasible pose over all
    Deltas)."""
    robot = _robot(tmp_path, "jd", joints="{max_angle_deg: 30, tripod_upper: 20}", diameter=44)
    source = _problem(tmp_path, "p", robot, clearance=4)
    problem = ho.load_problem(source)
    assert problem.clearance_limit == 48 and problem.joint_limits[-1] == pytest.approx(
        np.deg2rad(20)
    )
    res, rows, _ = _map(source, tmp_path / "m")
    deltas = np.linspace(*problem.delta_bounds, 21)
    poses = np.array([[float(r[a]) for a in AXES] for r in rows])
    chk = ho.check_poses(problem, np.repeat(poses, 21, axis=0), np.tile(deltas, len(rows)))
    assert chk.joint_angles is not None and chk.clearances is not None
    ok = chk.ok.reshape(-1, 21)
    worst = np.array(
        [chk.take([i]).worst()["normalised_margin"] for i in range(len(chk.ok))]
    ).reshape(-1, 21)
    limited = 0  # infeasible rows whose least violation is a joint angle or a clearance
    for i, r in enumerate(rows):
        assert bool(int(r["feasible"])) == bool(ok[i].any()), r
        runs = []
        for k in np.flatnonzero(ok[i]):
            if runs and runs[-1][1] == k - 1:
                runs[-1][1] = k
            else:
                runs.append([k, k])
        for part in filter(None, r["delta_intervals"].split(";")):  # proven: inside a run
            lo, hi = map(float, part.split(":"))  # (or a window between grid values)
            inside = (deltas[a] - 1e-12 <= lo <= hi <= deltas[b] + 1e-12 for a, b in runs)
            assert not runs or any(inside), r
        best = worst[i][ok[i]].max() if ok[i].any() else worst[i].max()
        assert float(r["margin_best"]) == pytest.approx(best, rel=1e-5, abs=1e-6), r
        k = int(np.argmin(np.abs(deltas - float(r["delta_best"]))))
        assert worst[i, k] == pytest.approx(best, abs=1e-9)
        if not ok[i].any():
            at = chk.take([i * 21 + k]).worst()["measure"]
            limited += at in ("joint_angle", "clearance")
    assert 0 < res.feasible < res.poses
    assert limited > 0  # the lazily evaluated parts decide some infeasible rows' margins


def test_the_problems_clearance_margin_counts(tmp_path):
    robot = _robot(tmp_path, "d", diameter=40)
    none, _, meta0 = _map(_problem(tmp_path, "c0", robot, clearance=0), tmp_path / "c0")
    some, _, meta8 = _map(_problem(tmp_path, "c8", robot, clearance=8), tmp_path / "c8")
    assert some.feasible < none.feasible
    assert meta8["margins"]["clearance_mm"] == 8
    assert meta8["margins"]["clearance_min_mm"] == 48
    assert meta0["margins"]["clearance_min_mm"] == 40
    # the same least distance from the diameter alone keeps the same poses
    alone, _, _ = _map(_robot(tmp_path, "d48", diameter=48), tmp_path / "d48")
    assert alone.feasible == some.feasible


def test_the_json_records_the_limits_only_when_given(tmp_path):
    _, _, plain = _map(PROBLEMS / "robots" / "default.yaml", tmp_path / "plain")
    assert set(plain["margins"]) == PLAIN_KEYS
    joints = _robot(tmp_path, "j", joints="{max_angle_deg: 30, hexapod_base: 25}")
    _, _, j = _map(joints, tmp_path / "j")
    assert set(j["margins"]) == PLAIN_KEYS | {"joint_limits_deg"}
    assert j["margins"]["joint_limits_deg"] == pytest.approx([25] * 6 + [30] * 12)
    _, _, d = _map(_robot(tmp_path, "d", diameter=48), tmp_path / "d")
    extra = {"leg_diameter_mm", "clearance_mm", "clearance_min_mm"}
    assert set(d["margins"]) == PLAIN_KEYS | extra
    assert (d["margins"]["leg_diameter_mm"], d["margins"]["clearance_mm"]) == (48, 0)
    # the force condition alone: its own entry only
    _, _, f = _map(PROBLEMS / "payload.yaml", tmp_path / "f")
    assert set(f["margins"]) == PLAIN_KEYS | {"force_caps_n"}


def test_without_the_data_no_joint_work_is_done(tmp_path, monkeypatch):
    """A robot without joint limits or diameter never reaches the joint-angle and
    pair-distance kernels, so its map is the plain condition's; with a diameter it does."""

    def refuse(*args):
        raise AssertionError("evaluated without the robot's data")

    monkeypatch.setattr(kernel, "joint_angles_batch", refuse)
    monkeypatch.setattr(kernel, "pair_distances_batch", refuse)
    res, rows, _ = _map(PROBLEMS / "robots" / "default.yaml", tmp_path / "b")
    assert 0 < res.feasible == sum(int(r["feasible"]) for r in rows)
    _map(PROBLEMS / "payload.yaml", tmp_path / "c")  # the force condition alone
    with pytest.raises(AssertionError, match="without the robot's data"):
        _map(_robot(tmp_path, "d", diameter=48), tmp_path / "d")
