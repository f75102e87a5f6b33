"""Joint angles and leg clearance (hybrid_opt.kinematics._joints): the angles against rotation
matrices built independently with scipy, the segment distance against brute force over a
grid of both segments' parameters, the interval enclosure against the numpy values over
boxes, and the CasADi form (values and derivatives) against numpy.

Units: mm, rad; squared distances mm^2.
"""

from __future__ import annotations

import copy

import casadi as ca
import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

import hybrid_opt as ho
from conftest import PROBLEMS
from hybrid_opt.kinematics import (
    DUAL_OPS,
    INTERVAL_OPS,
    JOINT_LEGS,
    JOINT_NAMES,
    PAIRS,
    Dual,
    Interval,
    home_directions,
    inverse_kinematics,
    joint_angle_cosines,
    joints_function,
    pair_distance_enclosure,
    segment_distance_sq,
    segment_enclosure_sq,
)
from hybrid_opt.kinematics._joints import NUMPY_SELECT, joint_directions
from hybrid_opt.kinematics._model import NUMPY_OPS
from hybrid_opt.problem import robot_from_dict

ROBOT_FILE = yaml.safe_load((PROBLEMS / "robots" / "default.yaml").read_text())


def _tilted_robot() -> ho.Robot:
    """The default robot with joints off their planes and a tool offset: every term of the
    split and of the home directions is exercised."""
    data = copy.deepcopy(ROBOT_FILE)
    data["tool_offset"] = [12.0, -7.0, 25.0]
    data["tripod"]["upper_joints"] = [
        [60 * np.cos(np.radians(a)), 60 * np.sin(np.radians(a)), -8.0 + 4 * k]
        for k, a in enumerate((90, 210, 330))
    ]
    data["hexapod"]["base_joints"] = [
        [150 * np.cos(np.radians(a)), 150 * np.sin(np.radians(a)), 3.0 * k]
        for k, a in enumerate((-10, 10, 110, 130, 230, 250))
    ]
    return robot_from_dict(data, "tilted.yaml")


ROBOTS = {
    "default": ho.load_robot(PROBLEMS / "robots" / "default.yaml"),
    "tilted": _tilted_robot(),
}


def _random_poses(rng, n):
    poses = rng.uniform(-1, 1, (n, 6)) * [40, 40, 50, 0.3, 0.3, 0.4]
    return poses, rng.uniform(0, 1, (n, 3))


# --- the configuration by hand (scipy rotations) ---------------------------------------------


def _configuration(robot: ho.Robot, poses: np.ndarray, deltas: np.ndarray) -> dict:
    """Every joint centre of each pose in the base frame, and the frames' rotations, from
    docs/model.md with scipy's rotations: ``R_E = Rx Ry Rz`` (intrinsic XYZ), ``R_AE =
    Rx(alpha_T) Ry(beta_T)``, ``R_A = R_E R_AE^T``, ``p_A = p_tool - R_A (p_AE + R_AE
    tool)``."""
    geo = robot.geometry
    tool = np.asarray(geo.tool_offset)
    q = (1 - deltas) * poses[:, 2:5]  # z_T, alpha_T, beta_T
    r_e = Rotation.from_euler("XYZ", poses[:, 3:6]).as_matrix()
    r_ae = Rotation.from_euler("XY", q[:, 1:3]).as_matrix()
    r_a = r_e @ r_ae.transpose(0, 2, 1)
    p_tool = poses[:, :3] + [0, 0, geo.h_hex + geo.h_tri] + tool
    p_ae = np.zeros((len(poses), 3))
    p_ae[:, 2] = geo.h_tri + q[:, 0]
    p_a = p_tool - np.einsum("nij,nj->ni", r_a, p_ae + r_ae @ tool)
    a_world = p_a[:, None] + np.einsum("nij,kj->nki", r_a, geo.platform_joints)
    c_world = p_a[:, None] + np.einsum("nij,kj->nki", r_a, geo.lower_joints)
    e_in_a = p_ae[:, None] + np.einsum("nij,kj->nki", r_ae, geo.upper_joints)
    e_world = p_a[:, None] + np.einsum("nij,nkj->nki", r_a, e_in_a)
    b_world = np.broadcast_to(geo.base_joints, a_world.shape)
    return {"r_a": r_a, "r_ae": r_ae, "b": b_world, "a": a_world, "c": c_world, "e": e_world}


def _angle(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Angles between vectors along the last axis, rad (atan2 of |x cross y| and x . y)."""
    return np.arctan2(np.linalg.norm(np.cross(x, y), axis=-1), np.einsum("...k,...k->...", x, y))


def _angles_by_hand(robot: ho.Robot, poses: np.ndarray, deltas: np.ndarray) -> np.ndarray:
    cfg = _configuration(robot, poses, deltas)
    home = _configuration(robot, np.zeros((1, 6)), np.zeros((1, 3)))
    hex_leg, hex_home = cfg["a"] - cfg["b"], (home["a"] - home["b"])[0]
    tri_leg, tri_home = cfg["e"] - cfg["c"], (home["e"] - home["c"])[0]
    to_a = cfg["r_a"].transpose(0, 2, 1)  # base frame -> A's frame
    to_e = cfg["r_ae"].transpose(0, 2, 1) @ to_a  # base frame -> E's frame
    return np.concatenate(
        [
            _angle(hex_leg, hex_home),
            _angle(np.einsum("nij,nkj->nki", to_a, hex_leg), hex_home),
            _angle(np.einsum("nij,nkj->nki", to_a, tri_leg), tri_home),
            _angle(np.einsum("nij,nkj->nki", to_e, tri_leg), tri_home),
        ],
        axis=1,
    )


# --- joint angles -------------------------------------------------------------------------


def test_names_and_pairs_are_the_documented_orders():
    assert len(JOINT_NAMES) == len(JOINT_LEGS) == 18
    assert JOINT_NAMES[0] == "hexapod base 1" and JOINT_NAMES[6] == "hexapod platform 1"
    assert JOINT_NAMES[12] == "tripod lower 7" and JOINT_NAMES[17] == "tripod upper 9"
    assert [int(n.split()[-1]) for n in JOINT_NAMES] == list(JOINT_LEGS)
    assert len(PAIRS) == 18 and len(set(PAIRS)) == 18
    assert PAIRS[:15] == tuple((i, j) for i in range(1, 7) for j in range(i + 1, 7))
    assert PAIRS[15:] == ((7, 8), (7, 9), (8, 9))


@pytest.mark.parametrize("name", sorted(ROBOTS))
@pytest.mark.parametrize("delta", [0.0, 0.3, 1.0, (0.2, 0.7, 0.9)])
def test_every_angle_is_zero_at_home_for_every_delta(name, delta):
    robot = ROBOTS[name]
    deltas = np.broadcast_to(np.asarray(delta, dtype=float), (1, 3)).copy()
    assert np.max(robot.joint_angles(np.zeros((1, 6)), deltas)) <= 1e-12
    cos, _ = joints_function(robot.geometry)(np.zeros(6), deltas[0])
    np.testing.assert_allclose(np.asarray(cos).ravel(), 1.0, rtol=0, atol=1e-14)
    # the legs' directions at pose 0 are the home directions whatever Delta is
    zero = np.zeros(1)
    kin = inverse_kinematics(NUMPY_OPS, robot.geometry, (zero,) * 6, tuple(deltas.T))
    home = home_directions(robot.geometry)
    groups = (home.hex_base, home.hex_platform, home.tri_lower, home.tri_upper)
    for vec, ref in zip(joint_directions(NUMPY_OPS, robot.geometry, kin), groups, strict=True):
        got = np.stack([np.broadcast_to(c, (len(ref), 1))[:, 0] for c in vec], axis=1)
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-15)


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_home_directions_are_the_home_legs(name):
    """Unit vectors along b_i -> a_i + (0, 0, h_hex) and c_j -> e_j + (0, 0, h_tri), the
    same in the carrying frames (at home every frame has the base's orientation)."""
    geo = ROBOTS[name].geometry
    home = home_directions(geo)
    hex_leg = geo.platform_joints + np.array([0, 0, geo.h_hex]) - geo.base_joints
    tri_leg = geo.upper_joints + np.array([0, 0, geo.h_tri]) - geo.lower_joints
    for got, leg in (
        (home.hex_base, hex_leg),
        (home.hex_platform, hex_leg),
        (home.tri_lower, tri_leg),
        (home.tri_upper, tri_leg),
    ):
        np.testing.assert_allclose(got, leg / np.linalg.norm(leg, axis=1)[:, None], atol=1e-15)
        assert not got.flags.writeable


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_angles_against_independent_rotations(name):
    robot = ROBOTS[name]
    poses, deltas = _random_poses(np.random.default_rng(11), 300)
    got = robot.joint_angles(poses, deltas)
    ref = _angles_by_hand(robot, poses, deltas)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12)
    assert got.max() > 0.3  # poses that tilt the joints well away from home
    # Delta 1 leaves the tripod at home: its lower and upper angles are then 0
    at_one = robot.joint_angles(poses, 1.0)
    assert np.max(at_one[:, 12:]) <= 1e-12 and np.min(at_one[:, :12].max(axis=1)) > 0


def test_a_pure_rotation_of_a_about_its_normal_turns_each_platform_joint_by_its_leg():
    """gamma turns A about its own z axis (Delta 1: the tripod stays home): seen from A
    each platform joint's leg turns; seen from the base each base joint's leg turns too, by
    a different angle; the tripod, riding on A, does not move relative to A or E."""
    robot = ROBOTS["default"]
    pose = np.array([[0, 0, 0, 0, 0, 0.2]])
    ang = robot.joint_angles(pose, 1.0)[0]
    ref = _angles_by_hand(robot, pose, np.ones((1, 3)))[0]
    np.testing.assert_allclose(ang, ref, atol=1e-12)
    assert np.all(ang[:12] > 0.01) and not np.allclose(ang[:6], ang[6:12])
    assert np.max(ang[12:]) <= 1e-12


def test_joint_angles_refuse_bad_input():
    robot = ROBOTS["default"]
    with pytest.raises(ho.InputError, match="delta must lie in"):
        robot.joint_angles(np.zeros((2, 6)), 1.5)
    with pytest.raises(ho.InputError, match="poses must have shape"):
        robot.leg_pair_distances(np.zeros((2, 5)), 0.5)


# --- the segment distance -----------------------------------------------------------------

coord = st.floats(-100, 100, allow_nan=False, allow_infinity=False)
vec3 = st.tuples(coord, coord, coord).map(np.array)
unit = st.floats(0, 1)
ratio = st.one_of(st.floats(-3, -0.1), st.floats(0.1, 3))


@st.composite
def segment_pairs(draw):
    """``(p, u, q, v)``: general, parallel, collinear (overlapping or end to end), crossing
    (the lines meet, inside or outside the segments) and sharing an end."""
    kind = draw(st.sampled_from(["general", "parallel", "collinear", "crossing", "shared"]))
    p, u = draw(vec3), draw(vec3)
    if np.linalg.norm(u) < 1.0:
        u = u + np.array([1.0, 0.0, 0.0])
    if kind == "general":
        q, v = draw(vec3), draw(vec3)
        if np.linalg.norm(v) < 1.0:
            v = v + np.array([0.0, 1.0, 0.0])
    elif kind == "parallel":
        q, v = draw(vec3), draw(ratio) * u
    elif kind == "collinear":
        q, v = p + draw(st.floats(-3, 3)) * u, draw(ratio) * u
    elif kind == "crossing":
        v = draw(vec3) + np.array([0.0, 0.0, 1.0])
        s0 = draw(st.one_of(unit, st.floats(-2, 3)))
        t0 = draw(st.one_of(unit, st.floats(-2, 3)))
        q = p + s0 * u - t0 * v  # p + s0 u = q + t0 v
    else:
        end = draw(st.sampled_from(["pp", "pq1", "p1q", "p1q1"]))
        v = draw(vec3) + np.array([0.0, 1.0, 0.0])
        q = {"pp": p, "pq1": p - v, "p1q": p + u, "p1q1": p + u - v}[end]
    return p, u, q, v


def _brute(p, u, q, v, n: int = 401) -> float:
    """The smallest distance over an n x n grid of both parameters (>= the true distance)."""
    s = np.linspace(0, 1, n)
    pts_p = p + s[:, None] * u
    pts_q = q + s[:, None] * v
    diff = pts_p[:, None, :] - pts_q[None, :, :]
    return float(np.sqrt(np.min(np.einsum("ijk,ijk->ij", diff, diff))))


def _comps(x: np.ndarray) -> tuple:
    return tuple(np.array([c]) for c in x)


@settings(max_examples=250, deadline=None, derandomize=True)
@given(segment_pairs())
def test_segment_distance_against_brute_force(seg):
    p, u, q, v = seg
    w = p - q
    dist = float(np.sqrt(segment_distance_sq(NUMPY_SELECT, _comps(w), _comps(u), _comps(v))[0]))
    n = 401
    grid = _brute(p, u, q, v, n)
    # the grid's nearest point to the closest pair is within half a step of each parameter
    slack = 0.5 / (n - 1) * (np.linalg.norm(u) + np.linalg.norm(v))
    assert dist <= grid + 1e-9
    assert dist >= grid - slack - 1e-9
    # the enclosure on point intervals contains it (also for parallel legs)
    enc = segment_enclosure_sq(_comps(w), _comps(u), _comps(v))
    scale = 1e-9 * (1 + np.dot(w, w) + np.dot(u, u) + np.dot(v, v))
    assert enc.lo[0] <= dist**2 + scale and dist**2 <= enc.hi[0] + scale


def test_segment_distance_exact_cases():
    """Crossing segments touch; parallel ones are apart by their offset or their gap;
    skew ones by the common normal."""
    sel = NUMPY_SELECT

    def dist(p, u, q, v):
        p, u, q, v = (np.asarray(x, dtype=float) for x in (p, u, q, v))
        return float(np.sqrt(segment_distance_sq(sel, _comps(p - q), _comps(u), _comps(v))[0]))

    assert dist([0, 0, 0], [2, 0, 0], [1, -1, 0], [0, 2, 0]) == pytest.approx(0, abs=1e-12)
    assert dist([0, 0, 0], [2, 0, 0], [1, -1, 3], [0, 2, 0]) == pytest.approx(3, abs=1e-12)
    assert dist([0, 0, 0], [2, 0, 0], [0.5, 4, 0], [3, 0, 0]) == pytest.approx(4, abs=1e-12)
    assert dist([0, 0, 0], [2, 0, 0], [5, 0, 0], [3, 0, 0]) == pytest.approx(3, abs=1e-12)
    assert dist([0, 0, 0], [2, 0, 0], [5, 0, 0], [-3, 0, 0]) == pytest.approx(0, abs=1e-12)
    # skew lines whose closest points lie beyond one segment's end: the end counts
    assert dist([0, 0, 0], [1, 0, 0], [3, -1, 2], [0, 2, 0]) == pytest.approx(np.sqrt(8))


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_pair_distances_against_brute_force_on_the_robot(name):
    """The 18 pairs in the order of PAIRS, from joint centres built independently (base
    frame, scipy rotations), against the grid."""
    robot = ROBOTS[name]
    poses, deltas = _random_poses(np.random.default_rng(5), 6)
    got = robot.leg_pair_distances(poses, deltas)
    cfg = _configuration(robot, poses, deltas)
    n = 201
    for k in range(len(poses)):
        bottoms = np.concatenate([cfg["b"][k], cfg["c"][k]])
        tops = np.concatenate([cfg["a"][k], cfg["e"][k]])
        for col, (i, j) in enumerate(PAIRS):
            p, u = bottoms[i - 1], tops[i - 1] - bottoms[i - 1]
            q, v = bottoms[j - 1], tops[j - 1] - bottoms[j - 1]
            grid = _brute(p, u, q, v, n)
            slack = 0.5 / (n - 1) * (np.linalg.norm(u) + np.linalg.norm(v))
            assert grid - slack - 1e-9 <= got[k, col] <= grid + 1e-9, (k, PAIRS[col])


def test_pair_distances_of_legs_that_meet_are_zero():
    """Two hexapod legs sharing a base joint touch there at every pose."""
    data = copy.deepcopy(ROBOT_FILE)
    base = [
        [150 * np.cos(np.radians(a)), 150 * np.sin(np.radians(a)), 0.0]
        for a in (0, 0, 120, 120, 240, 240)
    ]
    data["hexapod"]["base_joints"] = base
    robot = robot_from_dict(data, "shared.yaml")
    poses, deltas = _random_poses(np.random.default_rng(2), 20)
    d = robot.leg_pair_distances(poses, deltas)
    for pair in ((1, 2), (3, 4), (5, 6)):
        assert np.max(d[:, PAIRS.index(pair)]) <= 1e-9
    assert np.min(d[:, PAIRS.index((1, 3))]) > 10.0


# --- intervals ------------------------------------------------------------------------------


def _box(centre, half):
    return tuple(Interval(centre[:, k] - half[k], centre[:, k] + half[k]) for k in range(len(half)))


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1), st.sampled_from(sorted(ROBOTS)))
def test_enclosure_over_a_box_contains_the_numpy_values(seed, name):
    robot = ROBOTS[name]
    geo = robot.geometry
    rng = np.random.default_rng(seed)
    m = 8
    centre, d_c = _random_poses(rng, m)
    d_c = 0.05 + 0.9 * d_c
    half = np.concatenate([rng.uniform(0, 0.5, 3), rng.uniform(0, 5e-3, 3)])
    d_h = rng.uniform(0, 0.01, 3)
    kin = inverse_kinematics(INTERVAL_OPS, geo, _box(centre, half), _box(d_c, d_h))
    enc = pair_distance_enclosure(INTERVAL_OPS, geo, kin)
    cos = np.concatenate(
        [(c.lo, c.hi) for c in joint_angle_cosines(INTERVAL_OPS, geo, kin, home_directions(geo))],
        axis=1,
    )
    for _ in range(40):
        pts = centre + half * rng.uniform(-1, 1, centre.shape)
        dls = d_c + d_h * rng.uniform(-1, 1, d_c.shape)
        dist = robot.leg_pair_distances(pts, dls).T
        assert np.all(enc.lo <= dist + 1e-9) and np.all(dist <= enc.hi + 1e-9)
        c = np.cos(robot.joint_angles(pts, dls)).T
        assert np.all(cos[0] <= c + 1e-12) and np.all(c <= cos[1] + 1e-12)


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_enclosure_at_a_point_is_tight(name):
    robot = ROBOTS[name]
    geo = robot.geometry
    poses, deltas = _random_poses(np.random.default_rng(8), 200)
    kin = inverse_kinematics(INTERVAL_OPS, geo, _box(poses, np.zeros(6)), _box(deltas, np.zeros(3)))
    enc = pair_distance_enclosure(INTERVAL_OPS, geo, kin)
    ref = robot.leg_pair_distances(poses, deltas).T
    assert np.all(enc.lo <= ref + 1e-12) and np.all(ref <= enc.hi + 1e-12)
    assert np.max(enc.hi - enc.lo) <= 1e-9  # mm
    cos = joint_angle_cosines(INTERVAL_OPS, geo, kin, home_directions(geo))
    width = max(float(np.max(c.hi - c.lo)) for c in cos)
    assert width <= 1e-12


def test_dual_enclosure_bounds_the_distance_along_a_path():
    """Duals along a line through pose space: the centred form ``g(mid) - |g'| r`` stays
    below every sampled distance, the value part contains them, and at a point the
    derivative contains the central difference (and is narrow)."""
    robot = ROBOTS["default"]
    geo = robot.geometry
    rng = np.random.default_rng(4)
    m = 50
    poses, deltas = _random_poses(rng, m)
    deltas = 0.1 + 0.8 * deltas
    mid = np.concatenate([poses, deltas], axis=1)
    step = np.array([0.2, 0.2, 0.2, 2e-3, 2e-3, 2e-3, 5e-3, 5e-3, 5e-3])  # per unit of u
    duals = [
        Dual.variable(
            Interval(mid[:, k] - step[k], mid[:, k] + step[k]), Interval.point(np.full(m, step[k]))
        )
        for k in range(9)
    ]
    kd = inverse_kinematics(DUAL_OPS, geo, tuple(duals[:6]), tuple(duals[6:]))
    box = pair_distance_enclosure(DUAL_OPS, geo, kd)
    kp = inverse_kinematics(INTERVAL_OPS, geo, _box(poses, np.zeros(6)), _box(deltas, np.zeros(3)))
    at_mid = pair_distance_enclosure(INTERVAL_OPS, geo, kp)
    spread = box.der.mag()[..., 0]  # u in [-1, 1]
    lower = np.maximum(at_mid.lo - spread, box.val.lo)
    sampled = np.stack(
        [
            robot.leg_pair_distances(poses + u * step[:6], deltas + u * step[6:]).T
            for u in np.linspace(-1, 1, 21)
        ]
    )
    assert np.all(lower <= sampled + 1e-9)
    assert np.all(box.val.lo <= sampled + 1e-9) and np.all(sampled <= box.val.hi + 1e-9)
    # the derivative taken over the possible closest points only (over the whole square of
    # parameters this median is about 1 mm)
    assert np.median(sampled.min(axis=0) - lower) < 0.2  # mm
    # derivative at a point against central differences
    point = [
        Dual.variable(Interval.point(mid[:, k]), Interval.point(np.full(m, step[k])))
        for k in range(9)
    ]
    kq = inverse_kinematics(DUAL_OPS, geo, tuple(point[:6]), tuple(point[6:]))
    der = pair_distance_enclosure(DUAL_OPS, geo, kq).der
    h = 1e-5
    fd = (
        robot.leg_pair_distances(poses + h * step[:6], deltas + h * step[6:])
        - robot.leg_pair_distances(poses - h * step[:6], deltas - h * step[6:])
    ).T / (2 * h)
    tol = 1e-6 * (1 + np.abs(fd))
    assert np.all(der.lo[..., 0] - tol <= fd) and np.all(fd <= der.hi[..., 0] + tol)
    assert np.max(der.hi - der.lo) <= 1e-6


# --- CasADi -----------------------------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_casadi_form_equals_numpy(name):
    robot = ROBOTS[name]
    f = joints_function(robot.geometry)
    poses, deltas = _random_poses(np.random.default_rng(9), 40)
    angles = robot.joint_angles(poses, deltas)
    dist = robot.leg_pair_distances(poses, deltas)
    cos, sq = f.map(len(poses))(poses.T, deltas.T)
    np.testing.assert_allclose(np.asarray(cos).T, np.cos(angles), rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.sqrt(np.asarray(sq).T), dist, rtol=1e-12, atol=1e-9)
    assert isinstance(f, ca.Function) and f.size1_out(0) == f.size1_out(1) == 18


def test_casadi_derivative_of_the_distance_matches_finite_differences():
    """The squared distance's derivative through the branches (closest points inside a leg
    or at an end) is the true one: the NLP's constraint is C^1."""
    robot = ROBOTS["default"]
    f = joints_function(robot.geometry)
    pose, delta = ca.SX.sym("p", 6), ca.SX.sym("d", 3)
    _, sq = f(pose, delta)
    jac = ca.Function(
        "distance_jacobian", [pose, delta], [ca.jacobian(sq, ca.vertcat(pose, delta))]
    )
    poses, deltas = _random_poses(np.random.default_rng(12), 20)
    deltas = 0.05 + 0.9 * deltas
    h = np.array([1e-4] * 3 + [1e-7] * 3 + [1e-7] * 3)
    for k in range(len(poses)):
        x = np.concatenate([poses[k], deltas[k]])
        j = np.asarray(jac(x[:6], x[6:]))
        for col in range(9):
            dx = np.zeros(9)
            dx[col] = h[col]
            hi = robot.leg_pair_distances(x[None, :6] + dx[:6], x[None, 6:] + dx[6:])[0] ** 2
            lo = robot.leg_pair_distances(x[None, :6] - dx[:6], x[None, 6:] - dx[6:])[0] ** 2
            fd = (hi - lo) / (2 * h[col])
            np.testing.assert_allclose(j[:, col], fd, rtol=1e-5, atol=1e-3)


def test_home_distances_of_the_default_robot():
    """docs/model.md's check: the default robot's axis distances at home."""
    d = ROBOTS["default"].leg_pair_distances(np.zeros((1, 6)), 0.5)[0]
    for pair in ((1, 2), (3, 4), (5, 6)):
        assert d[PAIRS.index(pair)] == pytest.approx(52.0944533, abs=1e-6)
    for pair in ((1, 6), (2, 3), (4, 5)):
        assert d[PAIRS.index(pair)] == pytest.approx(88.9252373, abs=1e-6)
    np.testing.assert_allclose(d[15:], 60 * np.sqrt(3), rtol=0, atol=1e-9)
