"""The leg forces of a moving load (hybrid_opt.kinematics.dynamic_forces_function and
hybrid_opt.timing._forces), against rigid-body dynamics rebuilt by hand.

The hand computation (tests/_rigid_body_forces.py) takes a motion X(t) chosen here, the
model's split of each pose into platform A and the tripod, finite-differences every frame's
centre and rotation in time into com accelerations and angular velocities/accelerations,
builds the support wrenches ``F = 1e-3 m (a - g)``, ``M = 1e-3 (I w' + w x I w) + (c - p) x F``
and solves ``H f = W_A``, ``J_T^T f = J_E^T W_E`` with numpy. Units: N, mm, rad, s.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest
import yaml
from _rigid_body_forces import hand_forces, path_forces, static_forces

import hybrid_opt as ho
from conftest import PROBLEMS
from hybrid_opt.kinematics import dynamic_forces_function
from hybrid_opt.problem import problem_from_dict
from hybrid_opt.timing._forces import dynamic_forces, force_check

PAYLOAD = ho.load_problem(PROBLEMS / "payload.yaml")


def _rotated_inertia(rng, lo, hi):
    """A random symmetric positive definite inertia (kg mm^2), not diagonal in body axes."""
    w = rng.normal(size=3)
    t = np.linalg.norm(w)
    k = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]]) / t
    rot = np.eye(3) + np.sin(t) * k + (1 - np.cos(t)) * k @ k
    inertia = rot @ np.diag(rng.uniform(lo, hi, 3)) @ rot.T
    return (0.5 * (inertia + inertia.T)).tolist()


def _variant() -> ho.Problem:
    """The loaded robot with a tool offset, full inertia matrices, an external wrench at the
    tool and a tilted gravity: every term of the wrenches in play."""
    rng = np.random.default_rng(11)
    robot = yaml.safe_load((PROBLEMS / "robots" / "loaded.yaml").read_text())
    robot = copy.deepcopy(robot)
    robot["tool_offset"] = [12.0, -7.0, 55.0]
    robot["bodies"] = {
        "platform_a": {"mass": 4.0, "com": [3, -2, 15], "inertia": _rotated_inertia(rng, 8e3, 2e4)},
        "platform_e": {"mass": 1.5, "com": [-4, 2, 5], "inertia": _rotated_inertia(rng, 1e3, 3e3)},
    }
    spec = yaml.safe_load((PROBLEMS / "payload.yaml").read_text())
    spec["robot"] = robot
    spec["payload"] = {
        "mass": 12.0,
        "com": [25, -10, 60],
        "inertia": _rotated_inertia(rng, 5e4, 3e5),
        "wrench": [8.0, -5.0, -20.0, 300.0, -200.0, 150.0],
    }
    spec["gravity"] = [800.0, -500.0, -9700.0]
    return problem_from_dict(spec, "dynamic.yaml")


CASES = {"payload": PAYLOAD, "variant": _variant()}


def _smoothstep(t, duration):
    x = np.asarray(t, dtype=float) / duration
    return 3 * x**2 - 2 * x**3, (6 * x - 6 * x**2) / duration, (6 - 12 * x) / duration**2


def _motion(problem, duration):
    """A linear move in (pose, Delta) from the start to the goal, per-freedom Delta varying,
    along u = smoothstep(t / T): q(t), q'(t), q''(t) exactly."""
    p0, p1 = np.asarray(problem.start), np.asarray(problem.goal)
    d0, d1 = np.array([0.55, 0.3, 0.7]), np.array([0.2, 0.65, 0.4])
    dq = np.concatenate([p1 - p0, d1 - d0])

    def motion(t):
        s, _, _ = _smoothstep(t, duration)
        return p0 + np.outer(s, p1 - p0), d0 + np.outer(s, d1 - d0)

    def rates(t):
        _, sd, sdd = _smoothstep(t, duration)
        poses, deltas = motion(t)
        return np.hstack([poses, deltas]), np.outer(sd, dq), np.outer(sdd, dq)

    return motion, rates


def _library(problem, q, qd, qdd) -> np.ndarray:
    fn = dynamic_forces_function(problem.robot.geometry, problem.load)
    return np.array(fn.map(len(q))(q.T, qd.T, qdd.T)).T


@pytest.mark.parametrize("case", sorted(CASES))
def test_at_rest_the_dynamic_forces_are_the_static_forces(case):
    problem = CASES[case]
    robot, load = problem.robot, problem.load
    rng = np.random.default_rng(3)
    n = 40
    poses = rng.uniform(-1, 1, (n, 6)) * [40, 40, 40, 0.25, 0.25, 0.5] + [0, 0, 20, 0, 0, 0]
    deltas = rng.uniform(0, 1, (n, 3))
    zero = np.zeros((n, 9))
    f = _library(problem, np.hstack([poses, deltas]), zero, zero)
    static = robot.leg_forces(poses, deltas, load)
    scale = np.abs(static).max(axis=1, keepdims=True)
    assert np.all(np.abs(f - static) <= 1e-9 * scale), np.max(np.abs(f - static) / scale)
    # and the hand-built statics (the helper the dynamic comparison below relies on)
    hand = static_forces(robot, load, poses, deltas)
    assert np.all(np.abs(hand - static) <= 1e-9 * scale)


@pytest.mark.parametrize("case", sorted(CASES))
def test_dynamic_forces_match_rigid_body_dynamics_by_finite_differences(case):
    problem = CASES[case]
    robot, load = problem.robot, problem.load
    duration = 0.35  # s: fast enough for the inertia to matter
    motion, rates = _motion(problem, duration)
    t = np.linspace(0.01, duration - 0.01, 9)
    q, qd, qdd = rates(t)
    lib = _library(problem, q, qd, qdd)
    hand = hand_forces(robot, load, motion, t, h=1e-4)
    still = hand_forces(robot, load, motion, t, h=np.inf)
    err = float(np.max(np.abs(lib - hand)))
    moving = float(np.max(np.abs(hand - still)))
    scale = float(np.max(np.abs(hand)))
    msg = (
        f"{case}: |f_lib - f_hand| <= {err:.3g} N; dynamic part up to {moving:.1f} N; "
        f"forces up to {scale:.1f} N"
    )
    print(msg)
    assert moving > 10.0, msg  # the motion's own forces are not negligible
    assert err <= 1e-5 * scale, msg
    assert err <= 1e-5 * moving, msg
    # the rotational terms (I w' + w x I w) are part of what is compared: without the
    # bodies' inertia the hand forces differ by far more than the error
    flat = type(load)(
        tuple(type(b)(b.frame, b.mass, b.com) for b in load.bodies), load.gravity, load.wrench
    )
    no_inertia = hand_forces(robot, flat, motion, t, h=1e-4)
    assert np.max(np.abs(no_inertia - hand)) > 1e3 * max(err, 1e-9), msg


def test_timing_forces_along_a_path_match_the_chain_rule_by_hand():
    """timing._forces.dynamic_forces at (u, u', u'') of the nominal payload path against the
    hand computation with the path's frames differentiated in u."""
    path = ho.nominal_path(PAYLOAD)
    rng = np.random.default_rng(5)
    u = np.concatenate([[0.0, 1.0], rng.uniform(0, 1, 20)])
    sd = rng.uniform(0.0, 3.0, len(u))
    sdd = rng.uniform(-30.0, 30.0, len(u))
    lib = dynamic_forces(PAYLOAD, path, u, sd, sdd)
    hand = path_forces(PAYLOAD.robot, PAYLOAD.load, path.curve, u, sd, sdd, du=1e-4)
    static = PAYLOAD.robot.leg_forces(*path.curve(u), PAYLOAD.load)
    err = float(np.max(np.abs(lib - hand)))
    moving = float(np.max(np.abs(hand - static)))
    assert moving > 1.0
    assert err <= 1e-4 * moving, (err, moving)
    # at rest: the static forces exactly
    rest = dynamic_forces(PAYLOAD, path, u, np.zeros_like(u), np.zeros_like(u))
    np.testing.assert_allclose(rest, static, rtol=1e-9, atol=1e-9)


def test_uniform_slowing_brings_the_forces_exactly_to_their_caps():
    """force_check's stretch k: the motion slowed by k (u' / k, u'' / k^2) has its largest
    |f| / cap equal to 1 (exact at the checked points), and slowed less it breaks a cap."""
    problem = PAYLOAD.replace(margins={"force": 0.0})  # caps 155 N: the nominal holds still
    path = ho.nominal_path(problem)
    caps = problem.force_limits
    u = np.linspace(0.0, 1.0, 201)
    sd = 6.0 * np.sin(np.pi * u) + 0.5
    sdd = 60.0 * np.cos(np.pi * u)
    chk = force_check(problem, path, u, sd, sdd)
    assert np.all(np.abs(chk.static) <= caps)
    k = chk.stretch
    assert np.isfinite(k) and k > 1.0, k
    assert chk.ratio == pytest.approx(float(np.max(np.abs(chk.forces) / problem.robot.f_max)))
    slowed = dynamic_forces(problem, path, u, sd / k, sdd / k**2)
    worst = float(np.max(np.abs(slowed) / caps))
    assert worst == pytest.approx(1.0, abs=1e-9), worst
    faster = dynamic_forces(problem, path, u, sd / (0.999 * k), sdd / (0.999 * k) ** 2)
    assert np.max(np.abs(faster) / caps) > 1.0
    # the slowed forces are those of the hand computation too (A u'' + B u'^2 scales by 1/k^2)
    hand = path_forces(problem.robot, problem.load, path.curve, u, sd / k, sdd / k**2, du=1e-4)
    assert np.max(np.abs(hand - slowed)) < 1e-3
    # a check whose static forces already break a cap cannot be slowed into it
    over = force_check(PAYLOAD, path, u, sd, sdd)
    assert over.stretch == np.inf


def test_a_static_force_over_its_cap_is_not_timed_and_says_which_leg():
    """A path certified under one force margin, timed under a stricter one: its static
    force at rest is over the cap, which no time law can help; the reason names the leg."""
    import hybrid_opt as ho
    from hybrid_opt.errors import TimingError
    from hybrid_opt.runs import timing_path

    problem = ho.load_problem(PROBLEMS / "payload.yaml")
    path, why = timing_path(problem, ho.plan_optimal(problem))
    assert path is not None, why
    strict = problem.replace(margins={"force": 0.12})
    with pytest.raises(TimingError, match=r"static force of leg 2 .* over its limit .* N\): not"):
        ho.time_optimal_profile(strict, path)
