"""Static actuator forces under a load, checked independently of the model's Cramer solve.

Units: N, N mm, kg, mm, mm/s^2. The forces come from :meth:`Robot.leg_forces` (the model's
``static_leg_forces``); the checks rebuild the configuration (platform A, the tripod's q_T,
E) from :meth:`Robot.split` and the geometry, compute the support wrenches W_A and W_E from
the bodies by hand, and compare them with the forces by virtual work (finite differences of
the leg lengths under small rigid motions) and by equilibrium (H f = W_A).
"""

from __future__ import annotations

import copy

import numpy as np
import pytest
import yaml

import hybrid_opt as ho
from conftest import PROBLEMS
from hybrid_opt.kinematics import Body, Load
from hybrid_opt.problem import problem_from_dict, robot_from_dict

ROBOT_FILE = yaml.safe_load((PROBLEMS / "robots" / "default.yaml").read_text())
START_GOAL = {"start": [10, 10, 10, 0, 0, 0], "goal": [100, 80, 110, 0.15, 0.25, 0]}


def _problem(bodies=None, payload=None, gravity=None, tool_offset=None, f_max=None):
    robot = copy.deepcopy(ROBOT_FILE)
    if bodies is not None:
        robot["bodies"] = bodies
    if tool_offset is not None:
        robot["tool_offset"] = list(tool_offset)
    if f_max is not None:
        robot["actuators"]["f_max"] = f_max
    data = {"robot": robot, **START_GOAL}
    if payload is not None:
        data["payload"] = payload
    if gravity is not None:
        data["gravity"] = list(gravity)
    return problem_from_dict(data, "forces.yaml")


# --- the configuration and the support wrenches, by hand --------------------------------------


def _rot(axis_angle: np.ndarray) -> np.ndarray:
    """Rotations (N, 3, 3) by rotation vectors (N, 3) (Rodrigues)."""
    out = np.empty((len(axis_angle), 3, 3))
    for n, w in enumerate(axis_angle):
        t = np.linalg.norm(w)
        k = np.zeros(3) if t == 0 else w / t
        kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
        out[n] = np.eye(3) + np.sin(t) * kx + (1 - np.cos(t)) * kx @ kx
    return out


def _r_ae(q: np.ndarray) -> np.ndarray:
    """E's orientation in A's frame, Rx(alpha_T) Ry(beta_T), (N, 3, 3)."""
    ca, sa, cb, sb = np.cos(q[:, 1]), np.sin(q[:, 1]), np.cos(q[:, 2]), np.sin(q[:, 2])
    one, zero = np.ones_like(ca), np.zeros_like(ca)
    rx = np.stack([one, zero, zero, zero, ca, -sa, zero, sa, ca], axis=1).reshape(-1, 3, 3)
    ry = np.stack([cb, zero, sb, zero, one, zero, -sb, zero, cb], axis=1).reshape(-1, 3, 3)
    return rx @ ry


def _hex_legs(geo, p_a, r_a):
    """Leg vectors of the hexapod, base joint to platform joint, (N, 6, 3), mm."""
    return p_a[:, None, :] + np.einsum("nij,kj->nki", r_a, geo.platform_joints) - geo.base_joints


def _tri_legs(geo, q):
    """Leg vectors of the tripod in A's frame, lower joint to upper joint, (N, 3, 3), mm."""
    lift = np.zeros((len(q), 1, 3))
    lift[:, 0, 2] = q[:, 0] + geo.h_tri
    return np.einsum("nij,kj->nki", _r_ae(q), geo.upper_joints) + lift - geo.lower_joints


def _lengths(geo, p_a, r_a, q):
    hexl = np.linalg.norm(_hex_legs(geo, p_a, r_a), axis=2)
    tril = np.linalg.norm(_tri_legs(geo, q), axis=2)
    return np.concatenate([hexl, tril], axis=1)


def _frame_e(geo, p_a, r_a, q):
    """E's centre (N, 3) and orientation (N, 3, 3) in the base frame."""
    up = np.zeros((len(q), 3))
    up[:, 2] = q[:, 0] + geo.h_tri
    return p_a + np.einsum("nij,nj->ni", r_a, up), r_a @ _r_ae(q)


def _support(bodies, frame, p, r, g):
    """Static support wrench (N, 6) of a frame's bodies about its centre p: F = -1e-3 m g,
    M = (c - p) x F with c = p + R com."""
    w = np.zeros((len(p), 6))
    for b in bodies:
        if b.frame != frame:
            continue
        force = -1e-3 * b.mass * g
        arm = np.einsum("nij,j->ni", r, b.com)
        w[:, :3] += force
        w[:, 3:] += np.cross(arm, force)
    return w


def _wrenches(robot, load, p_a, r_a, q):
    """W_A about A's centre and W_E about E's centre (N, 6), N and N mm, base axes."""
    geo = robot.geometry
    p_e, r_e = _frame_e(geo, p_a, r_a, q)
    w_e = _support(load.bodies, "E", p_e, r_e, load.gravity)
    f_ext, m_ext = load.wrench[:3], load.wrench[3:]
    lever = np.einsum("nij,j->ni", r_e, geo.tool_offset)  # p_tool - p_E
    w_e[:, :3] -= f_ext
    w_e[:, 3:] -= m_ext + np.cross(lever, f_ext)
    w_a = _support(load.bodies, "A", p_a, r_a, load.gravity)
    w_a[:, :3] += w_e[:, :3]
    w_a[:, 3:] += w_e[:, 3:] + np.cross(p_e - p_a, w_e[:, :3])
    return w_a, w_e


def _random_body(rng, frame=None):
    """A random body: mass kg, com mm, a random positive definite inertia kg mm^2."""
    rot = _rot(rng.normal(size=(1, 3)))[0]
    moments = rng.uniform(2e3, 2e4, 3)
    inertia = rot @ np.diag(moments) @ rot.T
    inertia = 0.5 * (inertia + inertia.T)
    return {
        "mass": float(rng.uniform(0.5, 15)),
        "com": rng.uniform(-40, 40, 3).tolist(),
        "inertia": inertia.tolist(),
    }


def _random_case(seed: int, tool_offset):
    rng = np.random.default_rng(seed)
    bodies = {"platform_a": _random_body(rng), "platform_e": _random_body(rng)}
    payload = {
        **_random_body(rng),
        "wrench": (rng.uniform(-30, 30, 6) * [1, 1, 1, 200, 200, 200]).tolist(),
    }
    gravity = rng.normal(size=3) * 4000 + [0, 0, -9810]
    problem = _problem(bodies, payload, gravity, tool_offset)
    n = 40
    poses = rng.uniform(-1, 1, (n, 6)) * [40, 40, 40, 0.3, 0.3, 0.6]
    deltas = rng.uniform(0, 1, (n, 3))
    ev = problem.robot.evaluate(poses, deltas)
    keep = (ev["det_hex_ratio"] > 0.05) & (ev["det_tri_ratio"] > 0.05)
    assert keep.sum() >= 20
    return problem, poses[keep], deltas[keep]


def _configuration(robot, poses, deltas):
    """p_A, R_A, q_T of the poses, and a check that the hand-built legs and E are the
    model's (so that the perturbed configurations below are the robot's)."""
    sp = robot.split(poses, deltas)
    p_a, r_a, q = sp["p_a"], sp["r_a"], sp["q_tri"]
    geo = robot.geometry
    np.testing.assert_allclose(
        _lengths(geo, p_a, r_a, q), robot.leg_lengths(poses, deltas), rtol=0, atol=1e-9
    )
    p_e, r_e = _frame_e(geo, p_a, r_a, q)
    home_tool = geo.tool_offset + np.array([0, 0, geo.h_hex + geo.h_tri])
    np.testing.assert_allclose(
        p_e + np.einsum("nij,j->ni", r_e, geo.tool_offset), poses[:, :3] + home_tool, atol=1e-9
    )
    a, b, g = poses[:, 3], poses[:, 4], poses[:, 5]
    rx = _rot(np.column_stack([a, 0 * a, 0 * a]))
    ry = _rot(np.column_stack([0 * b, b, 0 * b]))
    rz = _rot(np.column_stack([0 * g, 0 * g, g]))
    np.testing.assert_allclose(r_e, rx @ ry @ rz, atol=1e-12)
    return p_a, r_a, q


# --- virtual work --------------------------------------------------------------------------


@pytest.mark.parametrize("tool_offset", [None, (12.0, -7.0, 55.0)], ids=["default", "tool"])
@pytest.mark.parametrize("seed", [1, 2])
def test_forces_do_the_work_of_the_support_wrench(seed, tool_offset):
    """sum_k f_k dl_k = W . twist for small rigid motions: platform A moved in 6 directions
    (E with it, q_T held: work of W_A) and the tripod's q_T in 3 (A held: work of W_E)."""
    problem, poses, deltas = _random_case(seed, tool_offset)
    robot, load = problem.robot, problem.load
    assert len(load.bodies) == 3 and np.any(load.wrench)
    geo = robot.geometry
    forces = robot.leg_forces(poses, deltas, load)
    assert forces.shape == (len(poses), 9)
    p_a, r_a, q = _configuration(robot, poses, deltas)
    w_a, w_e = _wrenches(robot, load, p_a, r_a, q)
    eps = 1e-5  # mm and rad
    worst = 0.0
    for k in range(6):  # A: translation along base axis k, or rotation about it (A's centre)
        d = np.zeros(6)
        d[k] = 1.0
        moved = []
        for sign in (1.0, -1.0):
            rot = _rot(np.tile(sign * eps * d[3:], (len(poses), 1)))
            moved.append(_lengths(geo, p_a + sign * eps * d[:3], rot @ r_a, q))
        dl = (moved[0] - moved[1]) / (2 * eps)
        np.testing.assert_allclose(dl[:, 6:], 0.0, atol=1e-9)  # E rides on A: tripod still
        lhs = np.sum(forces * dl, axis=1)
        rhs = w_a @ d
        scale = np.sum(np.abs(forces * dl), axis=1) + np.abs(rhs) + 1e-9
        worst = max(worst, float(np.max(np.abs(lhs - rhs) / scale)))
    for j in range(3):  # the tripod: q_T along (z_T, alpha_T, beta_T), A still
        dq = np.zeros(3)
        dq[j] = eps
        lp, lm = _lengths(geo, p_a, r_a, q + dq), _lengths(geo, p_a, r_a, q - dq)
        dl = (lp - lm) / (2 * eps)
        np.testing.assert_allclose(dl[:, :6], 0.0, atol=1e-9)
        (pe_p, re_p), (pe_m, re_m) = (
            _frame_e(geo, p_a, r_a, q + dq),
            _frame_e(geo, p_a, r_a, q - dq),
        )
        _, r_e = _frame_e(geo, p_a, r_a, q)
        vel = (pe_p - pe_m) / (2 * eps)
        spin = ((re_p - re_m) / (2 * eps)) @ np.transpose(r_e, (0, 2, 1))
        spin = 0.5 * (spin - np.transpose(spin, (0, 2, 1)))
        omega = np.stack([spin[:, 2, 1], spin[:, 0, 2], spin[:, 1, 0]], axis=1)
        lhs = np.sum(forces * dl, axis=1)
        rhs = np.sum(w_e[:, :3] * vel, axis=1) + np.sum(w_e[:, 3:] * omega, axis=1)
        scale = np.sum(np.abs(forces * dl), axis=1) + np.abs(rhs) + 1e-9
        worst = max(worst, float(np.max(np.abs(lhs - rhs) / scale)))
    print(f"virtual work: worst relative error {worst:.3g}")
    assert worst < 1e-6, f"virtual work off by {worst:.3g} (relative)"


def test_hexapod_forces_balance_the_platform_wrench():
    """sum_i f_i s_i = F_A and sum_i (R_A a_i) x f_i s_i = M_A, with H's columns."""
    problem, poses, deltas = _random_case(3, (4.0, 9.0, 30.0))
    robot, load = problem.robot, problem.load
    forces = robot.leg_forces(poses, deltas, load)
    p_a, r_a, q = _configuration(robot, poses, deltas)
    w_a, _ = _wrenches(robot, load, p_a, r_a, q)
    h = robot.hexapod_matrix(poses, deltas)
    s = h[:, :3, :]  # unit leg directions, columns
    np.testing.assert_allclose(np.linalg.norm(s, axis=1), 1.0, atol=1e-12)
    push = np.einsum("nki,ni->nk", s, forces[:, :6])  # sum_i f_i s_i
    turn = np.einsum("nki,ni->nk", h[:, 3:, :], forces[:, :6])  # moments about A's centre
    scale = np.einsum("nki,ni->nk", np.abs(h), np.abs(forces[:, :6])) + 1e-9
    assert np.max(np.abs(push - w_a[:, :3]) / scale[:, :3]) < 1e-9
    assert np.max(np.abs(turn - w_a[:, 3:]) / scale[:, 3:]) < 1e-9
    # and the directions are the legs' own (base joint to platform joint)
    legs = _hex_legs(robot.geometry, p_a, r_a)
    unit = legs / np.linalg.norm(legs, axis=2, keepdims=True)
    np.testing.assert_allclose(np.transpose(s, (0, 2, 1)), unit, atol=1e-12)


# --- known figures -------------------------------------------------------------------------


def test_home_symmetry_equal_forces_carry_the_weight():
    """On the default robot at home with centred masses the six hexapod forces are equal and
    carry the total weight, sum_i f_i s_i,z = 1e-3 m 9810 N (the tripod's three likewise
    carry what E holds)."""
    bodies = {
        "platform_a": {"mass": 4.0, "com": [0, 0, 15], "inertia": [9000, 9000, 16000]},
        "platform_e": {"mass": 1.5, "com": [0, 0, 5]},
    }
    problem = _problem(bodies, {"mass": 20.0, "com": [0, 0, 80]})
    robot = problem.robot
    home = np.zeros((1, 6))
    f = robot.leg_forces(home, 0.5, problem.load)[0]
    np.testing.assert_allclose(f[:6], f[0], rtol=1e-12)
    np.testing.assert_allclose(f[6:], f[6], rtol=1e-12)
    assert f[0] > 0 and f[6] > 0  # the legs hold the weight up: compression
    s_z = robot.hexapod_matrix(home, 0.5)[0, 2, :]
    total = 1e-3 * (4.0 + 1.5 + 20.0) * 9810
    assert abs(float(f[:6] @ s_z) - total) < 1e-9 * total
    tri = _tri_legs(robot.geometry, robot.split(home, 0.5)["q_tri"])[0]
    tri_z = tri[:, 2] / np.linalg.norm(tri, axis=1)
    carried = 1e-3 * (1.5 + 20.0) * 9810
    assert abs(float(f[6:] @ tri_z) - carried) < 1e-9 * carried
    # the robot alone (load None: its own bodies, default gravity)
    own = robot.leg_forces(home)[0]
    np.testing.assert_allclose(own[:6] @ s_z, 1e-3 * 5.5 * 9810, rtol=1e-12)


def test_an_offset_payload_near_the_yaw_singularity_needs_large_forces():
    """A 20 kg payload with com [30, 0, 80]: at yaw 1.5 rad (near the hexapod's singularity at
    pi/2) the largest leg force is many times the one at yaw 0."""
    problem = _problem(payload={"mass": 20.0, "com": [30, 0, 80]})
    f = problem.robot.leg_forces([[0, 0, 0, 0, 0, 0.0], [0, 0, 0, 0, 0, 1.5]], 0.5, problem.load)
    at_0, at_15 = np.abs(f).max(axis=1)
    msg = (
        f"max |f| {at_0:.1f} N at yaw 0, {at_15:.1f} N at yaw 1.5 rad (ratio "
        f"{at_15 / at_0:.2f}); forces at 1.5: {np.round(f[1], 1).tolist()}"
    )
    print(msg)
    assert at_15 / at_0 > 5, msg


# --- the API -------------------------------------------------------------------------------


def test_leg_forces_checks_its_input_and_defaults_to_the_robots_bodies(robot):
    assert robot.f_max is None and robot.bodies == ()
    np.testing.assert_array_equal(robot.leg_forces(np.zeros(6)), np.zeros((1, 9)))
    problem = _problem({"platform_a": {"mass": 3.0}}, f_max=[600] * 6 + [400] * 3)
    own = problem.robot.leg_forces(np.zeros((2, 6)), [0.2, 0.7])
    np.testing.assert_array_equal(
        own, problem.robot.leg_forces(np.zeros((2, 6)), 0.5, Load((Body("A", 3.0),)))
    )
    assert own.shape == (2, 9) and np.all(own[:, :6] > 0)
    np.testing.assert_array_equal(own[:, 6:], 0.0)  # nothing on E: the tripod carries nothing
    for args, words in (
        ((np.zeros((1, 6)) + 0j,), "real numbers"),
        ((np.zeros((1, 5)),), r"shape \(N, 6\)"),
        ((np.full((1, 6), np.nan),), "finite"),
        ((np.zeros((1, 6)), 1.5), r"\[0, 1\]"),
        ((np.zeros((1, 6)), 0.5, "heavy"), "load must be a Load"),
    ):
        with pytest.raises(ho.InputError, match=words):
            robot.leg_forces(*args)


def test_hand_built_robot_checks_force_limits_and_bodies(robot):
    fields = {
        "name": "r",
        "geometry": robot.geometry,
        "leg_min": robot.leg_min,
        "leg_max": robot.leg_max,
        "v_max": robot.v_max,
        "a_max": robot.a_max,
    }
    built = ho.Robot(**fields, f_max=np.full(9, 500), bodies=[Body("E", 1.0)])
    assert built.f_max.dtype == float and not built.f_max.flags.writeable
    assert isinstance(built.bodies, tuple) and built.bodies[0].frame == "E"
    for extra, words in (
        ({"f_max": np.zeros(9)}, r"Robot\.f_max: must be > 0"),
        ({"f_max": np.ones(8)}, r"Robot\.f_max: must be 9 finite numbers"),
        ({"f_max": np.full(9, np.inf)}, r"Robot\.f_max: must be 9 finite numbers"),
        ({"bodies": ("platform_a",)}, r"Robot\.bodies: must be a tuple of Body"),
        (
            {"bodies": (Body("A", 2.0, inertia=[100, 100, 0]),)},
            r"Robot\.bodies\[0\]\.inertia: not positive definite",
        ),
        (
            {"bodies": (Body("A", 2.0, inertia=[[100, 1, 0], [0, 100, 0], [0, 0, 100]]),)},
            r"Robot\.bodies\[0\]\.inertia: must be symmetric",
        ),
    ):
        with pytest.raises(ho.InputError, match=words):
            ho.Robot(**fields, **extra)


def test_robot_file_bodies_become_bodies_of_a_and_e():
    robot = robot_from_dict(
        {
            **ROBOT_FILE,
            "actuators": {"v_max": 30, "a_max": 100, "f_max": 600},
            "bodies": {
                "platform_a": {"mass": 4.0, "com": [0, 0, 15], "inertia": [9000, 9000, 16000]},
                "platform_e": {
                    "mass": 1.5,
                    "inertia": [[500, 20, 0], [20, 400, 0], [0, 0, 800]],
                },
            },
        },
        "bot.yaml",
    )
    np.testing.assert_array_equal(robot.f_max, 600.0)
    assert not robot.f_max.flags.writeable
    (a, e) = robot.bodies
    assert (a.frame, a.mass, e.frame, e.mass) == ("A", 4.0, "E", 1.5)
    np.testing.assert_array_equal(a.com, [0, 0, 15])
    np.testing.assert_array_equal(a.inertia, np.diag([9000, 9000, 16000]))
    np.testing.assert_array_equal(e.com, 0.0)
    np.testing.assert_array_equal(e.inertia, [[500, 20, 0], [20, 400, 0], [0, 0, 800]])
    only_e = robot_from_dict({**ROBOT_FILE, "bodies": {"platform_e": {"mass": 1.0}}}, "bot.yaml")
    assert [b.frame for b in only_e.bodies] == ["E"]
    assert robot_from_dict({**ROBOT_FILE, "bodies": {}}, "bot.yaml").bodies == ()


def test_the_shared_minor_cramer_solve_equals_a_dense_solve():
    """The hexapod forces from the Laplace minors shared by det H and the six numerators
    equal numpy's LU solve of H f = W_A on random poses (1e-12 relative)."""
    import hybrid_opt as ho
    from hybrid_opt.kinematics import NUMPY_OPS, inverse_kinematics
    from hybrid_opt.kinematics._loads import _columns, _hexapod_cramer, support_wrenches

    problem = ho.load_problem(PROBLEMS / "payload.yaml")
    rng = np.random.default_rng(7)
    poses = rng.uniform(-1, 1, (300, 6)) * [40, 40, 40, 0.25, 0.25, 0.3]
    deltas = rng.uniform(0, 1, (300, 3))
    cols = tuple(poses[:, k] for k in range(6))
    kin = inverse_kinematics(
        NUMPY_OPS, problem.robot.geometry, cols, tuple(deltas[:, k] for k in range(3))
    )
    w_a, _ = support_wrenches(NUMPY_OPS, problem.robot.geometry, kin, cols, problem.load)
    mine = np.array(_hexapod_cramer(_columns(kin)[0], w_a, kin.det_hex())).T
    h = problem.robot.hexapod_matrix(poses, deltas)
    w = np.column_stack([np.broadcast_to(np.asarray(x, float), (300,)) for x in w_a])
    dense = np.linalg.solve(h, w[..., None])[..., 0]
    assert np.max(np.abs(mine - dense) / np.maximum(1.0, np.abs(dense))) < 1e-12
