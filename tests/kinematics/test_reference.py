"""The figures of ../shared/reference reproduced (legs, both ratios) to 1e-6 relative."""

from __future__ import annotations

import numpy as np
import pytest

import hybrid_opt as ho
from conftest import read_reference

POSE = ["x", "y", "z", "alpha", "beta", "gamma"]


@pytest.mark.parametrize("name", ["default_robot_poses.csv", "paper_nominal_delta05.csv"])
def test_reference_figures(robot, name):
    ref = read_reference(name)
    poses = np.column_stack([ref[k] for k in POSE])
    ev = robot.evaluate(poses, ref["delta"])
    legs = np.column_stack([ref[f"l{i}"] for i in range(1, 10)])
    np.testing.assert_allclose(ev["legs"], legs, rtol=1e-6)
    np.testing.assert_allclose(ev["det_hex_ratio"], ref["det_hex_ratio"], rtol=1e-6)
    np.testing.assert_allclose(ev["det_tri_ratio"], ref["det_tri_ratio"], rtol=1e-6)
    # the public names of docs/model.md give the same numbers
    np.testing.assert_allclose(robot.leg_lengths(poses, ref["delta"]), legs, rtol=1e-6)
    np.testing.assert_allclose(
        robot.det_hex_ratio(poses, ref["delta"]), ref["det_hex_ratio"], rtol=1e-6
    )


def test_paper_nominal_matches_septic(paper):
    ref = read_reference("paper_nominal_delta05.csv")
    u = ho.sample_u(paper.samples)
    np.testing.assert_allclose(
        ho.nominal_poses(paper.start, paper.goal, u),
        np.column_stack([ref[k] for k in POSE]),
        rtol=1e-7,
        atol=1e-7,
    )


def _ring_rows(xs, ys):
    return [[1000 * x, 1000 * y, 0.0] for x, y in zip(xs, ys, strict=True)]


def test_external_stewart_data_set():
    """An outside check of the hexapod formula and the Euler convention (reference/README)."""
    h = 200.0
    robot = ho.problem.robot_from_dict(
        {
            "name": "stewart-public",
            "hexapod": {
                "base_joints": _ring_rows(
                    [0.0440, -0.1642, -0.1642, 0.0440, 0.1202, 0.1202],
                    [0.1642, 0.0440, -0.0440, -0.1642, -0.1202, 0.1202],
                ),
                "platform_joints": _ring_rows(
                    [-0.0391, -0.0878, -0.0878, -0.0391, 0.1269, 0.1269],
                    [0.1240, 0.0959, -0.0959, -0.1240, -0.0281, 0.0281],
                ),
                "home_height": 562.8,
            },
            "tripod": {
                "lower_joints": {"radius": 80, "angles_deg": [90, 210, 330]},
                "upper_joints": {"radius": 60, "angles_deg": [90, 210, 330]},
                "home_height": h,
            },
            "tool_offset": [0, 0, -h],
            "legs": {"min": 1, "max": 2000},
            "actuators": {"v_max": 30, "a_max": 100},
        }
    )
    ref = read_reference("stewart_ik_public_sample.csv")
    poses = np.column_stack(
        [1000 * ref["x"], 1000 * ref["y"], 1000 * ref["z"], ref["roll"], ref["pitch"], ref["yaw"]]
    )
    legs = robot.leg_lengths(poses, 1.0)[:, :6]
    ext = np.column_stack([ref[f"e{i}"] for i in range(1, 7)]) * 1000 + 570.0
    np.testing.assert_allclose(legs, ext, rtol=1e-6)


def test_home_is_normalised(robot):
    ev = robot.evaluate(np.zeros((1, 6)), 0.3)
    assert ev["det_hex_ratio"][0] == pytest.approx(1.0, abs=1e-12)
    assert ev["det_tri_ratio"][0] == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(ev["legs"][0, :6], 236.22, atol=0.005)
    np.testing.assert_allclose(ev["legs"][0, 6:], 231.86, atol=0.005)
    np.testing.assert_array_equal(robot.home_legs, ev["legs"][0])


def test_copies_match_shared_reference():
    """tests/reference holds copies of ../shared/reference (for clean clones); when the
    shared folder is there, the copies must be byte-identical to it."""
    from pathlib import Path

    from conftest import REFERENCE, ROOT

    shared = ROOT.parent / "shared" / "reference"
    if not shared.is_dir():
        pytest.skip("../shared/reference is not beside this checkout")
    for name in ("default_robot_poses.csv", "paper_nominal_delta05.csv"):
        assert (REFERENCE / name).read_bytes() == (shared / name).read_bytes()
    ext = Path(shared / "external" / "stewart_ik_public_sample.csv")
    assert (REFERENCE / ext.name).read_bytes() == ext.read_bytes()
