"""Singularities, Jacobians, the CasADi form and forward kinematics."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import hybrid_opt as ho


@pytest.mark.parametrize("z", [-20.0, 0.0, 15.0, 40.0])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_fichter_singularity(robot, z, sign):
    """det_hex_ratio = 0 at gamma = +-pi/2 with zero tilt, at every height, changing sign."""
    g = sign * np.pi / 2
    poses = np.array([[0, 0, z, 0, 0, g - 1e-3], [0, 0, z, 0, 0, g], [0, 0, z, 0, 0, g + 1e-3]])
    r = robot.det_hex_ratio(poses, 0.5)
    assert abs(r[1]) < 1e-9
    assert r[0] * r[2] < 0
    assert abs(r[0]) > 1e-6


def test_ratio_sign_flips_across_fichter_with_delta(robot):
    """The zero is independent of Delta (only the tilt split changes with it)."""
    for d in (0.0, 0.4, 1.0):
        assert abs(robot.det_hex_ratio([[5, -3, 10, 0, 0, np.pi / 2]], d)[0]) < 1e-9


def test_tripod_jacobian_against_finite_differences(robot):
    rng = np.random.default_rng(7)
    poses = rng.uniform(-1, 1, (20, 6)) * [30, 30, 40, 0.3, 0.3, 0.3]
    delta = rng.uniform(0, 1, (20, 3))
    jac = robot.tripod_jacobian(poses, delta)
    geo = robot.geometry
    q = robot.split(poses, delta)["q_tri"]
    from hybrid_opt.kinematics._model import NUMPY_OPS, tripod_leg_vectors

    def legs_of(qq):
        v, _ = tripod_leg_vectors(NUMPY_OPS, geo, tuple(qq[:, k] for k in range(3)))
        return np.sqrt(sum(np.broadcast_to(c, (3, len(qq))) ** 2 for c in v)).T

    for k, h in enumerate([1e-4, 1e-6, 1e-6]):
        dq = np.zeros(3)
        dq[k] = h
        fd = (legs_of(q + dq) - legs_of(q - dq)) / (2 * h)
        np.testing.assert_allclose(jac[:, :, k], fd, rtol=1e-6, atol=1e-6)


def test_hexapod_matrix_is_transpose_of_leg_jacobian(robot):
    """H^T maps a platform twist (v, omega) to leg rates: check against differences."""
    pose = np.array([[12, -7, 20, 0.1, -0.05, 0.2]])
    h = robot.hexapod_matrix(pose, 1.0)[0]  # delta 1: the tripod stays home
    eps = 1e-6
    for k in range(3):
        d = np.zeros(6)
        d[k] = eps
        fd = (robot.leg_lengths(pose + d, 1.0) - robot.leg_lengths(pose - d, 1.0))[0, :6] / (
            2 * eps
        )
        np.testing.assert_allclose(h[k], fd, atol=1e-6)


def test_numeric_and_casadi_agree(robot):
    f = robot.casadi_function
    rng = np.random.default_rng(3)
    poses = rng.uniform(-1, 1, (50, 6)) * [50, 50, 60, 0.4, 0.4, 0.6]
    delta = rng.uniform(0, 1, (50, 3))
    ev = robot.evaluate(poses, delta)
    for i in range(50):
        legs, rh, rt = f(poses[i], delta[i])
        np.testing.assert_allclose(np.array(legs).ravel(), ev["legs"][i], rtol=1e-9, atol=1e-9)
        assert float(rh) == pytest.approx(ev["det_hex_ratio"][i], rel=1e-9, abs=1e-9)
        assert float(rt) == pytest.approx(ev["det_tri_ratio"][i], rel=1e-9, abs=1e-9)
    assert isinstance(f, ca.Function)


def test_delta_shapes(robot):
    poses = np.array([[10, 10, 30, 0.1, 0.2, 0.0]] * 3)
    a = robot.leg_lengths(poses, 0.3)
    b = robot.leg_lengths(poses, np.full(3, 0.3))
    c = robot.leg_lengths(poses, np.full((3, 3), 0.3))
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(a, c)
    d = robot.leg_lengths(poses, np.array([[0.3, 0.9, 0.1]] * 3))
    assert not np.allclose(a, d)
    with pytest.raises(ho.InputError, match="delta must be"):
        robot.leg_lengths(poses, np.zeros((3, 2)))
    with pytest.raises(ho.InputError, match=r"poses must have shape"):
        robot.leg_lengths(np.zeros((3, 5)), 0.5)


def test_split_keeps_end_effector(robot):
    """Whatever Delta, forward kinematics of the legs returns the same end-effector pose."""
    pose = np.array([[30, -20, 50, 0.2, -0.15, 0.3]])
    for d in (0.0, 0.3, 0.7, 1.0):
        legs = robot.leg_lengths(pose, d)
        fk = ho.forward_kinematics(robot, legs, pose + np.array([[3, -3, 3, 0.05, 0.05, -0.05]]), d)
        np.testing.assert_allclose(fk.poses, pose, atol=1e-9)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(
    st.lists(st.floats(-1, 1), min_size=6, max_size=6),
    st.floats(0, 1),
)
def test_inverse_then_forward_round_trip(robot, x, d):
    pose = np.array([x]) * [40, 40, 50, 0.3, 0.3, 0.5]
    legs = robot.leg_lengths(pose, d)
    guess = pose + np.array([[2, -2, 2, 0.02, -0.02, 0.02]])
    fk = ho.forward_kinematics(robot, legs, guess, d)
    np.testing.assert_allclose(fk.poses, pose, atol=1e-8)
    split = robot.split(pose, d)
    np.testing.assert_allclose(fk.q_tri, split["q_tri"], atol=1e-8)


def test_forward_kinematics_reports_non_convergence(robot):
    legs = robot.leg_lengths(np.zeros((1, 6)), 0.5)
    legs[0, 0] = 10.0  # a leg far too short for any assembly
    with pytest.raises(ho.KinematicsError, match=r"did not converge|diverged|singular"):
        ho.forward_kinematics(robot, legs, np.zeros((1, 6)), 0.5)


def test_nominal_path_derivatives():
    u = np.linspace(0, 1, 41)
    s, ds, dds, ddds = ho.septic(u)
    assert s[0] == 0 and s[-1] == pytest.approx(1.0)
    for d in (ds, dds, ddds):
        assert abs(d[0]) < 1e-12 and abs(d[-1]) < 1e-9
    h = 1e-6
    up = np.clip(u + h, 0, 1)
    um = np.clip(u - h, 0, 1)
    inner = slice(1, -1)
    np.testing.assert_allclose(
        ((ho.septic(up)[0] - ho.septic(um)[0]) / (2 * h))[inner], ds[inner], atol=1e-6
    )
    np.testing.assert_allclose(
        ((ho.septic(up)[1] - ho.septic(um)[1]) / (2 * h))[inner], dds[inner], atol=1e-5
    )
    np.testing.assert_allclose(
        ((ho.septic(up)[2] - ho.septic(um)[2]) / (2 * h))[inner], ddds[inner], atol=1e-4
    )


def test_laplace_determinant_against_lapack(robot):
    """The model's 6x6 expansion (both back-ends use it) against numpy's LU determinant."""
    from hybrid_opt.kinematics._model import det3_columns, det6_laplace

    rng = np.random.default_rng(11)
    a = rng.normal(size=(200, 6, 6))
    mine = det6_laplace([a[:, r, :].T for r in range(6)])  # rows over the columns
    np.testing.assert_allclose(mine, np.linalg.det(a), rtol=1e-10, atol=1e-12)
    b = rng.normal(size=(200, 3, 3))
    np.testing.assert_allclose(
        det3_columns([[b[:, r, c] for r in range(3)] for c in range(3)]),
        np.linalg.det(b),
        rtol=1e-10,
        atol=1e-12,
    )
    poses = rng.uniform(-1, 1, (100, 6)) * [40, 40, 50, 0.3, 0.3, 0.5]
    h = robot.hexapod_matrix(poses, 0.4)
    np.testing.assert_allclose(
        robot.det_hex_ratio(poses, 0.4) * robot.det_hex_home, np.linalg.det(h), rtol=1e-10
    )
    j = robot.tripod_jacobian(poses, 0.4)
    np.testing.assert_allclose(
        robot.det_tri_ratio(poses, 0.4) * robot.det_tri_home, np.linalg.det(j), rtol=1e-10
    )


def test_laplace_determinant_stacked_and_entry_by_entry_agree():
    """The stacked minors (the interval back-ends) and the entry-by-entry ones (numpy and
    CasADi) are the same operations in the same order: bitwise the same numbers."""
    from hybrid_opt.kinematics._model import det6_laplace

    rng = np.random.default_rng(5)
    a = rng.normal(size=(6, 6, 50))  # rows, columns, batch
    stacked = det6_laplace([a[r] for r in range(6)])
    entries = det6_laplace([[a[r, c] for c in range(6)] for r in range(6)])
    np.testing.assert_array_equal(stacked, entries)
