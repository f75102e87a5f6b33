"""The joint problems of the suite on problems/robots/jointed.yaml (hexapod platform joints
limited to 25 deg, legs 30 mm thick): joint_limits.yaml, whose nominal Delta tilts a hexapod
platform joint over its limit and whose optimal path keeps every joint within it, and
joint_infeasible.yaml, whose goal breaks a joint limit for every Delta.

The angles and clearances are recomputed from the written path CSV (its poses and Deltas,
and the optimal curve rebuilt from its summary's control points), with
``Robot.joint_angles`` and ``Robot.leg_pair_distances``. Units: rad and deg as named, mm.
"""

from __future__ import annotations

import numpy as np
import pytest

import hybrid_opt as ho
from conftest import PROBLEMS, solve
from hybrid_opt.cli import main
from hybrid_opt.kinematics import JOINT_NAMES, PAIRS
from hybrid_opt.paths import nominal_of
from hybrid_opt.testing import DELTA, POSE, spline_between

LIMITS = ho.load_problem(PROBLEMS / "joint_limits.yaml")
INFEASIBLE = ho.load_problem(PROBLEMS / "joint_infeasible.yaml")


def _label(index: int) -> str:
    """``joint 1 (hexapod platform)`` for a 0-based index of JOINT_NAMES (the CLI's label)."""
    kind, leg = JOINT_NAMES[index].rsplit(" ", 1)
    return f"joint {leg} ({kind})"


def _poses_deltas(csv: dict) -> tuple[np.ndarray, np.ndarray]:
    return np.column_stack([csv[k] for k in POSE]), np.column_stack([csv[k] for k in DELTA])


@pytest.fixture(scope="module")
def limits_runs(tmp_path_factory):
    """``{method: (exit code, summary, path CSV)}`` of nominal and optimal."""
    out = tmp_path_factory.mktemp("joint_limits")
    return {m: solve(out, "joint_limits.yaml", m) for m in ("nominal", "optimal")}


def test_the_jointed_robot_limits_the_hexapod_tighter_than_the_tripod():
    robot = LIMITS.robot
    deg = np.degrees(robot.joint_max_angle)
    np.testing.assert_allclose(deg, [30] * 6 + [25] * 6 + [35] * 6)
    assert robot.leg_diameter == 30.0 and LIMITS.margins.clearance == 2.0
    # the legs fit side by side at home: the closest pair's axes leave room for the margin
    home = robot.leg_pair_distances(np.zeros((1, 6)), 0.5)[0]
    assert home.min() - robot.leg_diameter > LIMITS.margins.clearance
    assert PAIRS[int(np.argmin(home))] in {(1, 2), (3, 4), (5, 6)}


def test_nominal_breaks_a_hexapod_platform_joint(limits_runs):
    rc, summary, csv = limits_runs["nominal"]
    assert rc == 3 and summary["status"] == "not_certified" and not summary["certified"]
    poses, deltas = _poses_deltas(csv)
    np.testing.assert_array_equal(deltas, 0.5)  # the nominal path's constant Delta
    angles = LIMITS.robot.joint_angles(poses, deltas)
    worst = int(np.argmax(np.max(angles, axis=0) - LIMITS.robot.joint_max_angle))
    peak = float(np.degrees(angles[:, worst].max()))
    assert JOINT_NAMES[worst] == "hexapod platform 1"
    assert peak > 25.0
    # the reason names that joint, its largest angle and its limit
    assert f"{_label(worst)} at {peak:.1f} deg > 25" in summary["reason"], summary["reason"]
    assert summary["max_joint_angle_at"]["joint"] == "hexapod platform 1"
    assert summary["max_joint_angle_deg"] == pytest.approx(peak, abs=1e-9)
    np.testing.assert_allclose(
        csv["max_joint_angle_deg"], np.degrees(angles.max(axis=1)), rtol=1e-12, atol=1e-12
    )
    # only the joints break: legs, both ratios and the clearances are within their limits
    legs = LIMITS.robot.leg_lengths(poses, deltas)
    assert np.all(legs >= LIMITS.robot.leg_min) and np.all(legs <= LIMITS.robot.leg_max)
    clear = LIMITS.robot.leg_pair_distances(poses, deltas) - LIMITS.robot.leg_diameter
    assert clear.min() >= LIMITS.margins.clearance
    assert "stroke" not in summary["reason"] and "ratio" not in summary["reason"]


def test_optimal_keeps_every_joint_within_its_limit(limits_runs):
    rc, summary, csv = limits_runs["optimal"]
    assert rc == 0 and summary["status"] == "certified", summary["reason"]
    bounds = summary["certificate"]["min_lower_bound"]
    assert summary["certificate"]["proven"]
    assert bounds["joint_angle"] >= 0.0 and bounds["clearance"] >= 0.0
    robot = LIMITS.robot
    # the samples and a 10x denser grid of the curve rebuilt from the control points
    poses, deltas = _poses_deltas(csv)
    ud = np.linspace(0.0, 1.0, 10 * (len(csv["u"]) - 1) + 1)
    offsets, dense_deltas = spline_between(summary)(ud)
    dense = nominal_of(LIMITS).poses(ud)
    dense[:, :3] += offsets
    all_poses, all_deltas = np.vstack([poses, dense]), np.vstack([deltas, dense_deltas])
    angles = robot.joint_angles(all_poses, all_deltas)
    reserve = robot.joint_max_angle - angles  # rad, (N, 18)
    assert reserve.min() >= 0.0
    clear = robot.leg_pair_distances(all_poses, all_deltas) - robot.leg_diameter
    assert clear.min() >= LIMITS.margins.clearance
    # the proven bounds are lower bounds of what the curve reaches
    assert bounds["joint_angle"] <= reserve.min() + 1e-9
    assert bounds["clearance"] <= clear.min() - LIMITS.margins.clearance + 1e-9
    np.testing.assert_allclose(
        csv["max_joint_angle_deg"], np.degrees(angles[: len(poses)].max(axis=1)), rtol=1e-12
    )
    # the repair is the split: at the goal the planned Delta keeps the joints that the
    # nominal Delta of 0.5 tilts over their limits
    goal = poses[-1:]
    assert np.all(robot.joint_angles(goal, deltas[-1:]) <= robot.joint_max_angle)
    assert np.any(robot.joint_angles(goal, 0.5) > robot.joint_max_angle)
    assert np.all(deltas[-1] < 0.5)  # the tripod takes the larger share of the tilt
    # the NLP holds rows for the joints that came within 25 % of their limits (the seed's
    # Delta, 0.5 at the start, tilts hexapod platform 1 near its 25 deg), none for the legs,
    # whose least clearance (20 mm over the margin) is 0.67 of the diameter
    assert JOINT_NAMES.index("hexapod platform 1") + 1 in summary["joint_rows"]
    assert summary["clearance_rows"] == []


def test_joint_infeasible_goal_breaks_a_joint_for_every_delta():
    """Independent of the proof: on a grid of per-freedom Deltas some hexapod platform joint
    is over its limit at the goal, and nothing else breaks there."""
    robot = INFEASIBLE.robot
    g = np.linspace(0.0, 1.0, 11)
    grid = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    goal = np.repeat(INFEASIBLE.goal[None, :], len(grid), axis=0)
    over = robot.joint_angles(goal, grid) - robot.joint_max_angle  # rad
    assert np.all(over.max(axis=1) > 0.0)
    assert np.all(over[:, 6:12].max(axis=1) > 0.0)  # the hexapod platform joints
    legs = robot.leg_lengths(goal, grid)
    assert np.all(legs > robot.leg_min) and np.all(legs < robot.leg_max)
    assert robot.det_hex_ratio(goal, grid).min() > INFEASIBLE.margins.det_hex_ratio


def test_joint_infeasible_is_proven_by_check_and_solve(tmp_path, capsys):
    assert main(["check", str(PROBLEMS / "joint_infeasible.yaml")]) == 3
    text = capsys.readouterr().out
    scalar = (
        "breaks the singularity-free condition for every scalar Delta in [0, 1] (proven): joint "
    )
    assert scalar in text, text
    line = text[text.index(scalar) :].splitlines()[0]
    assert "(hexapod platform) above its angle limit on 100.0 %" in line, line
    rc, summary, _ = solve(tmp_path, "joint_infeasible.yaml", "optimal")
    assert rc == 3 and summary["status"] == "infeasible"
    reason = summary["reason"]
    assert reason.startswith("proven infeasible") and "for every" in reason, reason
    assert "(hexapod platform) above its angle limit" in reason, reason
