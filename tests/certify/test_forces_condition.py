"""The force condition in the dense check (hybrid_opt.certify: check_poses, certify_path).

On problems/payload.yaml (the loaded robot, f_max 155 N less 10 %: 139.5 N) the nominal path
with its constant Delta = 0.5 breaks a leg's force limit; the dense check must say which leg,
by how much and where, and the forces it reports must be the robot's. Without f_max the check
is the one it always was. The forces are also rebuilt by hand (tests/_rigid_body_forces.py:
the support wrenches of the bodies solved with numpy against H and J_T), so that a wrong
force in both the check and Robot.leg_forces is caught too.

Units: N, mm, rad.
"""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest
from _rigid_body_forces import static_forces

import hybrid_opt as ho
from conftest import PROBLEMS
from hybrid_opt.certify import dense_u

PAYLOAD = ho.load_problem(PROBLEMS / "payload.yaml")
CAP = 139.5  # N: (1 - 0.1) * 155, problems/robots/loaded.yaml and payload.yaml


def _without_f_max(problem: ho.Problem) -> ho.Problem:
    """The same problem (payload included) on the same robot with no force limits."""
    return problem.replace(robot=dataclasses.replace(problem.robot, f_max=None))


@pytest.fixture(scope="module")
def nominal_check():
    path = ho.nominal_path(PAYLOAD)
    cert, chk = ho.certify_path(PAYLOAD, path)
    u = dense_u(len(path.u))
    poses, deltas = path.curve(u)
    return SimpleNamespace(path=path, cert=cert, chk=chk, u=u, poses=poses, deltas=deltas)


def test_caps_are_the_robot_file_less_the_margin():
    np.testing.assert_allclose(PAYLOAD.force_limits, np.full(9, CAP), rtol=1e-15)
    np.testing.assert_array_equal(PAYLOAD.robot.f_max, np.full(9, 155.0))
    assert PAYLOAD.margins.force == pytest.approx(0.1)


def test_nominal_path_is_not_certified_and_names_the_leg_over_its_force_limit(nominal_check):
    nc = nominal_check
    cert, u, poses, deltas = nc.cert, nc.u, nc.poses, nc.deltas
    assert not cert.certified
    assert cert.proof is None and cert.skipped == "the dense check found a violation"
    forces = [v for v in cert.violations if v.measure == "force"]
    assert forces, [v.describe() for v in cert.violations]
    assert {v.measure for v in cert.violations} == {"force"}  # nothing else breaks it
    # independently: the hand-built static forces on the same dense grid
    hand = static_forces(PAYLOAD.robot, PAYLOAD.load, poses, deltas)
    over = np.abs(hand) > CAP
    legs_over = sorted({int(k) + 1 for k in np.flatnonzero(over.any(axis=0))})
    assert sorted({v.leg for v in forces}) == legs_over
    for v in forces:
        k = v.leg - 1
        assert v.limit == pytest.approx(CAP, rel=1e-12)
        assert v.value > CAP
        # the run is where the leg is over its cap, its worst point the largest |f| there
        run = (u >= v.u_from) & (u <= v.u_to)
        assert np.all(over[run, k])
        i0, i1 = np.flatnonzero(run)[[0, -1]]
        assert i0 == 0 or not over[i0 - 1, k]
        assert i1 == len(u) - 1 or not over[i1 + 1, k]
        worst = int(np.flatnonzero(run)[np.argmax(np.abs(hand[run, k]))])
        assert v.u_worst == pytest.approx(u[worst], abs=1e-12)
        assert v.value == pytest.approx(abs(hand[worst, k]), rel=1e-9)
        text = v.describe()
        assert f"leg {v.leg} force above its limit" in text and f"> {CAP:.3f} N" in text
        assert f"|f| {v.value:.3f}" in text
    # the problem file says the nominal's worst leg force is about 154 N
    top = max(forces, key=lambda v: v.value)
    assert 150.0 < top.value < 158.0, top.describe()
    reason = cert.reason()
    assert f"leg {top.leg} force above its limit" in reason, reason
    assert cert.worst["measure"] == "force" and cert.worst["leg"] == top.leg
    assert cert.worst["normalised_margin"] == pytest.approx(1 - top.value / CAP, rel=1e-9)
    # the planner reports the same
    res = ho.plan_nominal(PAYLOAD)
    assert res.status == ho.Status.NOT_CERTIFIED
    assert f"leg {top.leg} force above its limit" in res.reason, res.reason


def test_dense_force_figures_of_the_certificate(nominal_check):
    cert, poses, deltas = nominal_check.cert, nominal_check.poses, nominal_check.deltas
    hand = np.abs(static_forces(PAYLOAD.robot, PAYLOAD.load, poses, deltas))
    np.testing.assert_allclose(cert.max_force, hand.max(axis=0), rtol=1e-9)
    assert cert.max_force_ratio == pytest.approx(hand.max() / 155.0, rel=1e-9)
    assert cert.force_figures() == {
        "max_force_ratio": cert.max_force_ratio,
        "max_force": cert.max_force,
    }
    lb = cert.summary()["min_lower_bound"]
    assert "force" in lb and lb["force"] is None  # no proof after a dense violation


def test_pose_check_forces_are_the_robots_leg_forces(nominal_check):
    nc = nominal_check
    chk, u, poses, deltas = nc.chk, nc.u, nc.poses, nc.deltas
    robot, load = PAYLOAD.robot, PAYLOAD.load
    ref = robot.leg_forces(poses, deltas, load)
    assert chk.forces.shape == (len(u), 9)
    np.testing.assert_allclose(chk.forces, ref, rtol=1e-9, atol=1e-9)
    np.testing.assert_array_equal(chk.force_limits, PAYLOAD.force_limits)
    # random poses and per-freedom Deltas, against the hand-built statics too
    rng = np.random.default_rng(7)
    n = 60
    p = rng.uniform(-1, 1, (n, 6)) * [40, 40, 40, 0.25, 0.25, 0.5] + [0, 0, 20, 0, 0, 0]
    d = rng.uniform(0, 1, (n, 3))
    ev = robot.evaluate(p, d)
    keep = (ev["det_hex_ratio"] > 0.05) & (ev["det_tri_ratio"] > 0.05)
    p, d = p[keep], d[keep]
    assert len(p) >= 30
    pc = ho.check_poses(PAYLOAD, p, d)
    np.testing.assert_allclose(pc.forces, robot.leg_forces(p, d, load), rtol=1e-9, atol=1e-9)
    hand = static_forces(robot, load, p, d)
    np.testing.assert_allclose(pc.forces, hand, rtol=1e-9, atol=1e-9)
    # ok: the old condition and every |f| within its cap
    old = ho.check_poses(_without_f_max(PAYLOAD), p, d)
    within = np.all(np.abs(hand) <= CAP, axis=1)
    assert within.any() and (~within).any()  # both kinds among the poses
    np.testing.assert_array_equal(pc.ok, old.ok & within)
    # take() keeps the forces with their poses
    sub = pc.take(slice(3, 9))
    np.testing.assert_array_equal(sub.forces, pc.forces[3:9])


def test_without_f_max_the_check_is_as_before(nominal_check):
    nc = nominal_check
    path, chk, u, poses, deltas = nc.path, nc.chk, nc.u, nc.poses, nc.deltas
    plain = _without_f_max(PAYLOAD)
    assert plain.force_limits is None and plain.load.bodies  # the load is still there
    old = ho.check_poses(plain, poses, deltas)
    assert old.forces is None and old.force_limits is None
    for name in ("legs", "det_hex_ratio", "det_tri_ratio", "stroke_margin", "deltas"):
        np.testing.assert_array_equal(getattr(old, name), getattr(chk, name), err_msg=name)
    np.testing.assert_array_equal(old.lo, chk.lo)
    np.testing.assert_array_equal(old.hi, chk.hi)
    assert old.delta_bounds == chk.delta_bounds
    # by hand: the singularity-free condition of the legs and ratios
    robot, m = plain.robot, plain.margins
    legs = robot.leg_lengths(poses, deltas)
    np.testing.assert_allclose(old.legs, legs, rtol=0, atol=1e-12)
    ok = (
        np.all((legs >= robot.leg_min + m.stroke) & (legs <= robot.leg_max - m.stroke), axis=1)
        & (robot.det_hex_ratio(poses, deltas) >= m.det_hex_ratio)
        & (robot.det_tri_ratio(poses, deltas) >= m.det_tri_ratio)
    )
    np.testing.assert_array_equal(old.ok, ok)
    assert old.all_ok and not chk.all_ok  # only the forces break the nominal path
    assert not [v for v in old.violations(u) if v.measure == "force"]
    assert old.worst(u)["measure"] != "force"
    # and the nominal path is certified once the force limits are gone
    cert_plain, _ = ho.certify_path(plain, path)
    assert cert_plain.certified, cert_plain.reason()
    assert cert_plain.max_force is None and cert_plain.force_figures() == {}
    assert set(cert_plain.summary()["min_lower_bound"]) == {
        "stroke",
        "det_hex_ratio",
        "det_tri_ratio",
        "offset",
    }
