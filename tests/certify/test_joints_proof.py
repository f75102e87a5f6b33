"""Proofs with the joint-angle and clearance conditions: over every u of a path (prove_path's
``joint_angle`` and ``clearance`` rows) and over every Delta of an end pose.

The proven lower bounds (rad, mm) must never exceed the minima on a fine sample and should be
close to them; a limit that only a point between the dense check's grid points breaks must be
found by the proof (proven violated there); an end whose joints break their limits for every
Delta is proven infeasible, naming the joint. The separating-plane bound of a pair's distance
is checked against brute force.

Units: mm, rad.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import event, given, settings
from hypothesis import strategies as st

import hybrid_opt as ho
from conftest import PROBLEMS
from hybrid_opt.certify import delta_admissible_set, dense_u
from hybrid_opt.certify._joint_rows import (
    closest_directions,
    corner_projections,
    distance_lower,
    norm_up,
)
from hybrid_opt.certify._path_proof import prove_path
from hybrid_opt.kinematics import INTERVAL_OPS, Interval, inverse_kinematics
from hybrid_opt.paths._enclosure import PathEnclosure

PAPER = ho.load_problem(PROBLEMS / "paper.yaml")
ROBOT = PAPER.robot
FREE = {"lo_legs": 0.0, "hi_legs": 1e4, "eps_hex": 0.0, "eps_tri": 0.0}
FINE = np.linspace(0.0, 1.0, 100_001)


def _fine(p0, p1, delta):
    poses = ho.nominal_poses(p0, p1, FINE)
    return ROBOT.joint_angles(poses, delta), ROBOT.leg_pair_distances(poses, delta)


# --- the separating plane ------------------------------------------------------------------------


@settings(max_examples=40, deadline=None)
@given(
    st.lists(st.floats(-1.0, 1.0), min_size=6, max_size=6),
    st.floats(0.0, 1.0),
)
def test_separating_plane_bound_is_below_and_at_the_distance(pose, delta):
    """At a pose (point intervals) the bound equals the distance to 1e-6 mm and is never
    above it."""
    p = np.array(pose) * [40.0, 40.0, 40.0, 0.3, 0.3, 0.5]
    exact = ROBOT.leg_pair_distances(p[None], delta)[0]
    pts = tuple(Interval.point(np.array([x])) for x in p)
    d = Interval.point(np.array([delta]))
    kin = inverse_kinematics(INTERVAL_OPS, ROBOT.geometry, pts, (d, d, d))
    n, _, _ = closest_directions(ROBOT, tuple(np.array([x]) for x in p), (np.array([delta]),) * 3)
    lb = distance_lower(corner_projections(ROBOT, kin, INTERVAL_OPS, n), norm_up(n))[:, 0]
    assert np.all(lb <= exact + 1e-9), (lb - exact).max()
    assert np.all(lb >= exact - 1e-6), (exact - lb).max()


def test_separating_plane_with_any_direction_stays_below_the_distance():
    """Any n gives a sound bound (only its tightness needs the closest direction)."""
    rng = np.random.default_rng(3)
    p = np.array([20.0, -10.0, 30.0, 0.1, -0.2, 0.3])
    exact = ROBOT.leg_pair_distances(p[None], 0.4)[0]
    pts = tuple(Interval.point(np.array([x])) for x in p)
    d = Interval.point(np.array([0.4]))
    kin = inverse_kinematics(INTERVAL_OPS, ROBOT.geometry, pts, (d, d, d))
    for _ in range(20):
        n = tuple(rng.normal(size=(18, 1)) for _ in range(3))
        lb = distance_lower(corner_projections(ROBOT, kin, INTERVAL_OPS, n), norm_up(n))[:, 0]
        assert np.all(lb <= exact + 1e-9)


# --- over every u -------------------------------------------------------------------------------


_coord = st.floats(-1.0, 1.0)


@pytest.mark.slow
@settings(max_examples=12, deadline=None)
@given(
    st.lists(_coord, min_size=6, max_size=6),
    st.lists(_coord, min_size=6, max_size=6),
    st.floats(0.0, 1.0),
    st.floats(0.97, 1.05),
    st.floats(0.97, 1.03),
)
def test_bounds_never_above_the_sampled_minimum(start, goal, delta, angle_scale, dist_scale):
    """A random nominal path at a constant Delta, limits near the sampled extremes: the
    proven lower bounds of ``max_angle - theta`` (rad) and of the clearance (mm) are at most
    their minima on 100,001 points, and a proven path keeps every sampled value within."""
    scale = np.array([30.0, 30.0, 30.0, 0.15, 0.15, 0.3])
    p0 = np.array(start) * scale + [0, 0, 20, 0, 0, 0]
    p1 = np.array(goal) * scale + [0, 0, 20, 0, 0, 0]
    ang, dist = _fine(p0, p1, delta)
    limits = np.clip(ang.max(axis=0) * angle_scale + 1e-4, 1e-3, np.pi)
    least = float(dist.min()) * dist_scale
    proof = prove_path(
        ROBOT,
        PathEnclosure(p0, p1, delta),
        np.linspace(0.0, 1.0, 201),
        **FREE,
        joint_limits=limits,
        clearance=least,
    )
    lb = proof.min_lower_bound
    sampled_joint = float(np.min(limits - ang))
    sampled_clear = float(np.min(dist - least))
    assert lb["joint_angle"] <= sampled_joint + 1e-9, (lb["joint_angle"], sampled_joint)
    assert lb["clearance"] <= sampled_clear + 1e-9, (lb["clearance"], sampled_clear)
    event("proven" if proof.proven else "not proven")
    if proof.proven:
        assert lb["joint_angle"] >= 0.0 and lb["clearance"] >= 0.0
        assert sampled_joint >= 0.0 and sampled_clear >= 0.0
    if sampled_joint < 0 or sampled_clear < 0:
        assert not proof.proven


def test_paper_nominal_bounds_are_tight():
    """On the paper's nominal path (constant Delta 0.5) the bounds are within 1e-4 rad and
    0.05 mm of the fine minima (limits 40 deg, least distance 30 mm)."""
    p0, p1 = PAPER.start, PAPER.goal
    ang, dist = _fine(p0, p1, 0.5)
    limits = np.full(18, np.deg2rad(40.0))
    proof = prove_path(
        ROBOT,
        PathEnclosure(p0, p1, 0.5),
        dense_u(101),
        **FREE,
        joint_limits=limits,
        clearance=30.0,
    )
    assert proof.proven, proof.reason()
    gap_joint = float(np.min(limits - ang)) - proof.min_lower_bound["joint_angle"]
    gap_clear = float(np.min(dist - 30.0)) - proof.min_lower_bound["clearance"]
    print(f"gaps: joint {gap_joint:.3g} rad, clearance {gap_clear:.3g} mm")
    assert 0.0 <= gap_joint < 1e-4
    assert 0.0 <= gap_clear < 0.05


@pytest.mark.parametrize("measure", ["joint_angle", "clearance"])
def test_a_break_between_the_dense_points_is_found_by_the_proof(measure):
    """A limit that the path breaks only between the points of certify_path's dense grid
    (1001 points for 101 samples): the dense check passes, the proof finds the break. The
    path's joint 3 (hexapod base) peaks at u = 0.4165, between grid points."""
    p0 = np.array([-28.099, 37.81, 43.396, 0.129, -0.008, -0.214])
    p1 = np.array([24.15, 33.882, 5.968, 0.016, -0.023, 0.345])
    dense = dense_u(101)
    poses = ho.nominal_poses(p0, p1, dense)
    ang_d, dist_d = ROBOT.joint_angles(poses, 0.5), ROBOT.leg_pair_distances(poses, 0.5)
    ang, dist = _fine(p0, p1, 0.5)
    if measure == "joint_angle":
        # the joint whose continuous maximum most exceeds its maximum on the dense grid
        k = int(np.argmax(ang.max(axis=0) - ang_d.max(axis=0)))
        limit = 0.5 * (ang.max(axis=0)[k] + ang_d.max(axis=0)[k])
        assert ang_d[:, k].max() < limit < ang[:, k].max()
        limits = np.full(18, np.pi)
        limits[k] = limit
        kwargs = {"joint_limits": limits}
    else:
        k = int(np.argmax(dist_d.min(axis=0) - dist.min(axis=0)))
        least = 0.5 * (dist.min(axis=0)[k] + dist_d.min(axis=0)[k])
        assert dist[:, k].min() < least < dist_d[:, k].min()
        kwargs = {"clearance": least}
    proof = prove_path(ROBOT, PathEnclosure(p0, p1, 0.5), dense, **FREE, **kwargs)
    assert not proof.proven
    spots = [s for s in proof.unproven if s.measure == measure]
    assert spots, proof.reason()
    worst_u = (
        FINE[np.argmax(ang[:, k])] if measure == "joint_angle" else FINE[np.argmin(dist[:, k])]
    )
    assert any(s.u_lo - 1e-3 <= worst_u <= s.u_hi + 1e-3 for s in spots), (worst_u, proof.reason())
    assert any(s.violated for s in spots), proof.reason()
    assert proof.min_lower_bound[measure] < 0.0


# --- over every Delta of an end -------------------------------------------------------------------


def _with_joints(problem, max_deg, diameter=None):
    robot = dataclasses.replace(
        problem.robot,
        joint_max_angle=np.full(18, np.deg2rad(max_deg)),
        leg_diameter=diameter,
    )
    return dataclasses.replace(problem, robot=robot)


@pytest.mark.parametrize("per_freedom", [False, True], ids=["scalar", "per_freedom"])
def test_an_end_beyond_its_joint_limits_is_proven_infeasible_for_every_delta(per_freedom):
    """The paper's goal has scalar Deltas that keep the strokes ([0.206, 0.383]); with joints
    limited to 24 deg no Delta does, and the proof says which joint."""
    m = PAPER.margins
    common = {
        "lo_legs": ROBOT.leg_min,
        "hi_legs": ROBOT.leg_max,
        "eps_hex": m.det_hex_ratio,
        "eps_tri": m.det_tri_ratio,
        "per_freedom": per_freedom,
    }
    free = delta_admissible_set(ROBOT, PAPER.goal, **common)
    assert free.feasible
    limited = delta_admissible_set(
        ROBOT, PAPER.goal, **common, joint_limits=np.full(18, np.deg2rad(24.0))
    )
    if not per_freedom:
        assert limited.proven_empty, limited.reason()
        assert "joint 1 (hexapod base) above its angle limit" in limited.reason()
    # whatever is decided agrees with sampled Deltas
    problem = _with_joints(PAPER, 24.0)
    rng = np.random.default_rng(1)
    for boxes, want in ((limited.admissible, True), (limited.inadmissible, False)):
        for box in boxes[:100]:
            d = rng.uniform(box[:, 0], box[:, 1], size=(20, box.shape[0]))
            d = np.repeat(d, 3, axis=1) if box.shape[0] == 1 else d
            chk = ho.check_poses(problem, np.repeat(PAPER.goal[None], 20, axis=0), d)
            assert np.all(chk.ok == want)
    # a scalar Delta that keeps the strokes breaks a joint there
    chk = ho.check_poses(problem, PAPER.goal[None], 0.3)
    assert any(v.measure == "joint_angle" for v in chk.violations())


def test_clearance_excludes_deltas_where_two_legs_come_too_close():
    """With a least distance between the paper goal's pair distances over Delta, some
    Deltas are proven inadmissible by clearance, and each decided box agrees with samples."""
    m = PAPER.margins
    deltas = np.linspace(0.0, 1.0, 401)
    dist = ROBOT.leg_pair_distances(np.repeat(PAPER.goal[None], len(deltas), 0), deltas)
    least = float(np.median(dist.min(axis=1)))
    dset = delta_admissible_set(
        ROBOT,
        PAPER.goal,
        lo_legs=0.0,
        hi_legs=1e4,
        eps_hex=m.det_hex_ratio,
        eps_tri=m.det_tri_ratio,
        clearance=least,
    )
    assert len(dset.inadmissible) and len(dset.admissible)
    assert any(measure == "clearance" for measure, _ in dset.excluded_by)
    for box in dset.admissible[:, 0, :]:
        inside = (deltas >= box[0]) & (deltas <= box[1])
        assert np.all(dist[inside].min(axis=1) >= least - 1e-9)
    for box, (measure, pair) in zip(dset.inadmissible[:, 0, :], dset.excluded_by, strict=True):
        if measure == "clearance":
            inside = (deltas >= box[0]) & (deltas <= box[1])
            assert np.all(dist[inside, pair - 1] < least + 1e-9)


def test_a_margin_exactly_zero_along_the_path_is_left_unproven_without_deep_bisection():
    """Legs 1 and 2 are closest at their base joints over the first part of the paper's
    nominal path, so their distance there is the constant base-joint spacing; a least
    distance equal to it leaves a margin that is exactly 0 on that part. The proof cannot
    prove it (rounding) and must not bisect every interval to the last level (200 x 4096
    intervals): it stops where a bisection no longer raises the bound, and says which pair."""
    p0, p1 = PAPER.start, PAPER.goal
    _, dist = _fine(p0, p1, 0.5)
    spacing = float(np.linalg.norm(ROBOT.geometry.base_joints[0] - ROBOT.geometry.base_joints[1]))
    u_end = FINE[np.argmax(np.abs(dist[:, 0] - spacing) > 1e-9)]  # where the spacing ends
    assert u_end > 0.3
    assert np.all(dist[FINE < 0.9 * u_end] >= spacing - 1e-9)  # no pair closer before it
    proof = prove_path(
        ROBOT,
        PathEnclosure(p0, p1, 0.5),
        np.linspace(0.0, 0.9 * u_end, 201),
        **FREE,
        clearance=spacing,
    )
    assert not proof.proven and not proof.violated
    assert proof.intervals < 5_000, proof.intervals
    assert {s.leg for s in proof.unproven if s.measure == "clearance"} >= {1}
    assert -1e-6 < proof.min_lower_bound["clearance"] < 0.0
