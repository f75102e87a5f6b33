"""The split factors Delta that make each of many poses singularity-free, proven by one
interval branch and bound over Delta for all of them at once (a workspace map's proofs).

The proof per box is :func:`hybrid_opt.certify.delta_admissible_set`'s (the centred forms of
:mod:`hybrid_opt.certify._delta_boxes`, with the same margins and the same optional force,
joint and clearance rows); what differs is the schedule. Every level evaluates the boxes of
every pose still open as one numpy batch (each box carries its pose, mm and rad), so the
interval model's cost per array operation is paid once per level, not once per pose. Before
the full evaluation, a box is tested on the plain interval enclosure of the nine legs (about
a tenth of the cost): a box with a leg beyond its stroke limit for every Delta inside is
proven inadmissible without the determinants, forces, joints or pair distances, and a
scalar box with a leg that straddles its limit is cut again (on the legs alone while wide,
then where the plain enclosures of every margin leave it open) before it is evaluated in
full. The plain enclosure of ``det H`` is taken in a form with less dependency than the
model's (:func:`~hybrid_opt.certify._plain_enclosures.plain_kinematics`). Both
enclosures run compiled where the kernel cache has their programs
(:mod:`hybrid_opt.certify._box_kernels`: the same bounds, bit for bit).

A box proven admissible has every Delta inside singularity-free; a box proven inadmissible
has one margin < 0 for every Delta inside; a box left at the resolution or at its pose's box
budget is undecided, so an admissible window is never proven away.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from hybrid_opt.certify._box_kernels import leg_bounds, plain_bounds
from hybrid_opt.certify._delta_boxes import (
    _delta_bounds,
    _evaluate_deltas,
    _resolution,
    _split,
    _split_dim,
)
from hybrid_opt.certify._joint_rows import (
    closest_directions,
    corner_projections,
    cos_limits,
    cos_limits_below,
    distance_lower,
    joint_cosines,
    norm_up,
)
from hybrid_opt.certify._margins import _HEX, _TRI, _force_margins, _Limits, force_enclosure
from hybrid_opt.certify._plain_enclosures import leg_enclosure, plain_kinematics
from hybrid_opt.errors import InputError
from hybrid_opt.kinematics import (
    INTERVAL_OPS,
    VECTOR_OPS,
    Interval,
    check_float_environment,
    down,
    inverse_kinematics,
    up,
)

__all__ = ["DeltaSets", "delta_sets_batch"]

_plus, _sub, _dot = VECTOR_OPS.plus, VECTOR_OPS.sub, VECTOR_OPS.dot
_cross, _matvec = VECTOR_OPS.cross, VECTOR_OPS.matvec

#: the width (a fraction of the bounds) down to which a scalar box whose legs straddle a
#: stroke limit is cut on the leg test alone
_NARROW = 1.0 / 64
#: boxes evaluated per numpy batch (bounds the memory of one level: about 60 MB per 8,192)
_BATCH = 8192


@dataclass(frozen=True)
class DeltaSets:
    """The proven Delta sets of P poses, as flat lists of boxes with the pose of each.

    Boxes have shape (K, d, 2) (``[..., 0]`` lower, ``[..., 1]`` upper ends; d = 1 for a
    scalar Delta, 3 for z, alpha, beta).

    Attributes
    ----------
    poses : int
        P.
    bounds : np.ndarray, shape (d, 2)
        The Delta set searched.
    admissible, admissible_pose : np.ndarray, shapes (K, d, 2) and (K,)
        Boxes proven singularity-free for every Delta inside, and their poses (0..P-1).
    undecided, undecided_pose : np.ndarray, shapes (U, d, 2) and (U,)
        Boxes left at the resolution or at the pose's budget (or, with ``stop_when_feasible``,
        not searched once the pose had an admissible box).
    boxes : np.ndarray of int, shape (P,)
        Boxes evaluated per pose (the leg pre-test and the full evaluation count one).
    time_s : float
    whole : bool
        Whether the whole of ``bounds`` was searched for every pose (no ``start`` boxes):
        only then can a pose be proven infeasible.
    """

    poses: int
    bounds: np.ndarray
    admissible: np.ndarray
    admissible_pose: np.ndarray
    undecided: np.ndarray
    undecided_pose: np.ndarray
    boxes: np.ndarray
    time_s: float
    whole: bool = True

    @property
    def feasible(self) -> np.ndarray:
        """(P,) bool: some box proven admissible."""
        out = np.zeros(self.poses, dtype=bool)
        out[self.admissible_pose] = True
        return out

    @property
    def infeasible(self) -> np.ndarray:
        """(P,) bool: every Delta of the bounds proven inadmissible (none when only ``start``
        boxes were searched: a pose whose start boxes are all inadmissible is not proven
        infeasible outside them)."""
        if not self.whole:
            return np.zeros(self.poses, dtype=bool)
        open_ = self.feasible.copy()
        open_[self.undecided_pose] = True
        return ~open_

    @property
    def undecided_poses(self) -> np.ndarray:
        """(P,) bool: neither proven feasible nor proven infeasible."""
        return ~self.feasible & ~self.infeasible

    def widest(self) -> tuple[np.ndarray, np.ndarray]:
        """The widest admissible box of each pose that has one: poses (F,) and boxes
        (F, d, 2)."""
        if len(self.admissible) == 0:
            return self.admissible_pose, self.admissible
        size = np.prod(self.admissible[..., 1] - self.admissible[..., 0], axis=1)
        order = np.lexsort((-size, self.admissible_pose))  # per pose, widest first
        owner = self.admissible_pose[order]
        first = order[np.r_[True, owner[1:] != owner[:-1]]]
        return self.admissible_pose[first], self.admissible[first]

    def witness(self) -> np.ndarray:
        """(P, d): the midpoint of each pose's widest admissible box (nan where none)."""
        out = np.full((self.poses, self.bounds.shape[0]), np.nan)
        rows, box = self.widest()
        out[rows] = 0.5 * box[..., 0] + 0.5 * box[..., 1]
        return out


def delta_sets_batch(
    robot,
    poses,
    *,
    lo_legs,
    hi_legs,
    eps_hex: float,
    eps_tri: float,
    delta_bounds=(0.0, 1.0),
    per_freedom: bool = False,
    start=None,
    parts=(4,),
    resolution: float | None = None,
    max_boxes: int = 64,
    stop_when_feasible: bool = False,
    pretest: str = "legs",
    narrow: float = _NARROW,
    force_caps=None,
    load=None,
    joint_limits=None,
    clearance=None,
) -> DeltaSets:
    """Prove, for each pose, which split factors make it singularity-free.

    Parameters
    ----------
    robot : Robot-like
    poses : array_like, shape (P, 6)
        End poses (mm, rad), exact floats.
    lo_legs, hi_legs, eps_hex, eps_tri, force_caps, load, joint_limits, clearance
        The condition, as for :func:`hybrid_opt.certify.delta_admissible_set`.
    delta_bounds : (lo, hi) or array_like, shape (d, 2)
        The Delta set to search.
    per_freedom : bool
        False: one scalar Delta (1-D boxes); True: boxes of (z, alpha, beta).
    start : (lo, hi, pose) arrays, shapes (B, d), (B, d) and (B,), optional
        The boxes to search (within ``delta_bounds``); default the whole bounds for every
        pose. A pose with no box is neither feasible nor undecided.
    parts : sequence of int
        Slices a box is cut into along its most influential side, per level (the last
        repeated): a level costs mostly its fixed number of array operations until it holds
        a few thousand boxes, so more slices at deep levels (few boxes) mean fewer levels.
        Each pose's boxes are cut alike whatever other poses share the batch.
    resolution : float, optional
        A side narrower than this is not cut (default ``1e-6`` of the widest side of
        ``delta_bounds``, ``1e-4`` per freedom, as
        :func:`~hybrid_opt.certify.delta_admissible_set`).
    max_boxes : int
        Budget of boxes evaluated per pose; a pose's boxes left when it runs out are
        undecided.
    stop_when_feasible : bool
        Stop searching a pose at the level that proves one of its boxes admissible.
    pretest : {"legs", "plain", "none"}
        What each box is tested on before the full evaluation: ``legs``, the plain interval
        enclosure of the legs (proves boxes inadmissible; worth it where most are);
        ``plain``, the plain enclosure of every margin, on the start boxes and on the slices
        of a box cut on it alone (proves boxes admissible, at about a quarter of the full
        evaluation's cost; worth it where most are); ``none``.
    narrow : float
        A scalar box the pretest leaves open is cut again without the full evaluation
        while it is wider than this fraction of the bounds' widest side (with ``legs``, a
        box straddling a stroke limit gets the plain test first once it is no wider than
        the larger of this and 1/64).
    Returns
    -------
    DeltaSets

    Raises
    ------
    InputError
        Poses not of shape (P, 6) or not finite; bad bounds, resolution or budget.
    """
    t0 = time.perf_counter()
    check_float_environment()
    limits = _Limits.make(
        lo_legs,
        hi_legs,
        eps_hex,
        eps_tri,
        force_caps=force_caps,
        load=load,
        joint_limits=joint_limits,
        clearance=clearance,
    )
    pose_arr = np.asarray(poses, dtype=float)
    if pose_arr.ndim != 2 or pose_arr.shape[1] != 6 or not np.all(np.isfinite(pose_arr)):
        raise InputError("poses must be a finite array of shape (P, 6) (mm, rad)")
    bounds = _delta_bounds(delta_bounds, per_freedom)
    d, n_poses = bounds.shape[0], pose_arr.shape[0]
    resolution = _resolution(bounds, resolution)
    if pretest not in ("legs", "plain", "none"):
        raise InputError(f"pretest: {pretest!r}: give legs, plain or none")
    if not 0.0 < narrow <= 1.0:
        raise InputError(f"narrow: {narrow!r}: give a fraction in (0, 1]")
    parts = tuple(int(k) for k in np.atleast_1d(parts))
    if not parts or min(parts) < 2 or isinstance(max_boxes, bool) or int(max_boxes) < 1:
        raise InputError("parts must be >= 2 and max_boxes >= 1")
    if start is None:
        lo = np.repeat(bounds[None, :, 0], n_poses, axis=0)
        hi = np.repeat(bounds[None, :, 1], n_poses, axis=0)
        owner = np.arange(n_poses)
    else:
        lo, hi, owner = (np.asarray(a) for a in start)
        lo, hi = lo.reshape(-1, d).astype(float), hi.reshape(-1, d).astype(float)
        owner = owner.reshape(-1).astype(np.int64)
        if len(lo) != len(owner) or len(hi) != len(owner) or np.any(lo > hi):
            raise InputError("start boxes: lo, hi (B, d) with lo <= hi and a pose each")
    used = np.zeros(n_poses, dtype=np.int64)
    adm, adm_pose, und, und_pose = [], [], [], []
    level = 0
    span = float(np.max(bounds[:, 1] - bounds[:, 0]))
    narrow, coarse = max(span * narrow, resolution), max(span * narrow, span * _NARROW, resolution)
    # the plain pretest: on the start boxes and the slices of a box cut on it alone (a box
    # the full evaluation left open is seldom proven on the plain enclosures of its slices)
    plain_ok = np.ones(len(lo), dtype=bool)
    while len(lo):
        # a pose's budget: its boxes beyond it are left undecided
        count = np.bincount(owner, minlength=n_poses)
        over = used[owner] + count[owner] > max_boxes
        if over.any():
            und.append(np.stack([lo[over], hi[over]], axis=-1))
            und_pose.append(owner[over])
            lo, hi, owner, plain_ok = lo[~over], hi[~over], owner[~over], plain_ok[~over]
            if not len(lo):
                break
        used += np.bincount(owner, minlength=n_poses)
        ok, dead, dim, cut_plain = _level(
            robot, pose_arr, lo, hi, owner, limits, resolution, pretest, narrow, plain_ok, coarse
        )
        boxes = np.stack([lo, hi], axis=-1)
        adm.append(boxes[ok])
        adm_pose.append(owner[ok])
        rest = ~(ok | dead)
        stuck = rest & (dim < 0)
        und.append(boxes[stuck])
        und_pose.append(owner[stuck])
        go = rest & (dim >= 0)
        if stop_when_feasible and ok.any():
            done = np.zeros(n_poses, dtype=bool)
            done[owner[ok]] = True
            left = go & done[owner]
            und.append(boxes[left])
            und_pose.append(owner[left])
            go &= ~left
        if not go.any():
            break
        cut = parts[min(level, len(parts) - 1)]
        level += 1
        # the pose and the plain pretest's flag ride along as two more columns, never cut
        # (_split drops empty slices)
        own = np.stack([owner[go].astype(float), cut_plain[go].astype(float)], axis=1)
        lo, hi = _split(np.hstack([lo[go], own]), np.hstack([hi[go], own]), dim[go], cut)
        owner, plain_ok = lo[:, d].astype(np.int64), lo[:, d + 1] > 0.5
        lo, hi = lo[:, :d], hi[:, :d]
    empty = np.zeros((0, d, 2))
    none = np.zeros(0, dtype=np.int64)
    return DeltaSets(
        poses=n_poses,
        bounds=bounds,
        admissible=np.concatenate(adm) if adm else empty,
        admissible_pose=np.concatenate(adm_pose) if adm_pose else none,
        undecided=np.concatenate(und) if und else empty,
        undecided_pose=np.concatenate(und_pose) if und_pose else none,
        boxes=used,
        time_s=time.perf_counter() - t0,
        whole=start is None,
    )


def _level(robot, poses, lo, hi, owner, limits, resolution, pretest, narrow, plain_ok, coarse):
    """One level: ``ok`` (proven admissible), ``dead`` (proven inadmissible), the side to
    cut (-1: none wider than the resolution) and whether the box was cut on the plain
    pretest alone, of each box (M,), in batches of :data:`_BATCH`. ``plain_ok`` (M,): the
    boxes the ``plain`` pretest applies to.

    With the ``legs`` pretest a scalar box whose legs' plain enclosure straddles a stroke
    limit is cut again without the full evaluation while it is wider than ``coarse``, and
    below that, when the plain test of every margin leaves it open, while it is wider than
    ``narrow`` (its cuts' tests cost less than the full evaluation would: the box holding
    one leg's crossing of its limit is mostly proven inadmissible by another leg once narrow
    enough); a box whose legs hold is given the plain test before the full evaluation. With
    the ``plain`` pretest a scalar box it leaves open is likewise cut again while wider than
    ``narrow``.
    A box the plain tests decide gets no side to cut (it is not cut)."""
    m, d = lo.shape
    ok = np.zeros(m, dtype=bool)
    dead = np.zeros(m, dtype=bool)
    dim = np.full(m, -1, dtype=np.int64)
    full = np.ones(m, dtype=bool)
    if pretest == "legs":
        dead, fine = _legs_test(robot, poses, lo, hi, owner, limits)
        full = ~dead
        width = hi[:, 0] - lo[:, 0]
        if d == 1:
            cut = full & ~fine & (width > coarse)
            dim[cut] = 0
            full &= ~cut
        # the legs hold (or a narrow scalar box straddles a limit): test the rest plainly
        plain = np.flatnonzero(full & (fine | (d == 1)))
        if plain.size:
            p_ok, p_dead = _plain_test(robot, poses, lo[plain], hi[plain], owner[plain], limits)
            ok[plain], dead[plain] = p_ok, p_dead & ~p_ok
            full[plain] = ~(p_ok | p_dead)
        if d == 1:
            cut = full & ~fine & (width > narrow)
            dim[cut] = 0
            full &= ~cut
    elif pretest == "plain" and plain_ok.any():
        sel = np.flatnonzero(plain_ok)
        p_ok, p_dead = _plain_test(robot, poses, lo[sel], hi[sel], owner[sel], limits)
        ok[sel], dead[sel] = p_ok, p_dead & ~p_ok
        full = ~(ok | dead)
        if d == 1:
            cut = full & plain_ok & ((hi[:, 0] - lo[:, 0]) > narrow)
            dim[cut] = 0
            full &= ~cut
    cut_plain = dim == 0 if pretest == "plain" and d == 1 else np.zeros(m, dtype=bool)
    todo = np.flatnonzero(full)
    for s in range(0, len(todo), _BATCH):
        idx = todo[s : s + _BATCH]
        q = poses[owner[idx]]
        pts = tuple(Interval.point(q[:, k].copy()) for k in range(6))
        batch = _evaluate_deltas(robot, pts, lo[idx], hi[idx], limits)
        mg = batch.margins
        good_rows = mg.lo >= 0.0
        good_rows[_HEX] &= batch.rh.lo > 0.0
        good_rows[_TRI] &= batch.rt.lo > 0.0
        b_ok = np.all(good_rows, axis=0)
        dead_rows = mg.hi < 0.0
        dead_rows[_HEX] |= batch.rh.hi <= 0.0
        dead_rows[_TRI] |= batch.rt.hi <= 0.0
        ok[idx] = b_ok
        dead[idx] = dead_rows.any(axis=0) & ~b_ok
        dim[idx] = _split_dim(batch, ~good_rows, lo[idx], hi[idx], resolution)
    return ok, dead, dim, cut_plain


def _box_intervals(q: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[tuple, tuple]:
    """The point intervals of poses (M, 6) and the Delta boxes ``lo``, ``hi`` (M, d) as the
    model's arguments (a scalar Delta is one quantity for all three freedoms)."""
    pts = tuple(Interval.point(q[:, k].copy()) for k in range(6))
    if lo.shape[1] == 1:
        x = Interval(lo[:, 0].copy(), hi[:, 0].copy())
        return pts, (x, x, x)
    return pts, tuple(Interval(lo[:, j].copy(), hi[:, j].copy()) for j in range(3))


def _legs_test(robot, poses, lo, hi, owner, limits) -> tuple[np.ndarray, np.ndarray]:
    """On the plain interval enclosure of the legs (no derivatives, no determinants), per
    box (M,): ``dead``, a leg beyond a stroke limit for every Delta of the box; ``fine``,
    every leg within its limits for every Delta of the box."""
    m = lo.shape[0]
    dead, fine = np.zeros(m, dtype=bool), np.zeros(m, dtype=bool)
    for s in range(0, m, _BATCH):
        sl = slice(s, min(m, s + _BATCH))
        q = poses[owner[sl]]
        legs = leg_bounds(robot, q, lo[sl], hi[sl])  # compiled, where the kernel is at hand
        if legs is None:
            legs = leg_enclosure(robot.geometry, *_box_intervals(q, lo[sl], hi[sl]))
        below = legs - limits.lo[:, None]
        above = limits.hi[:, None] - legs
        dead[sl] = np.any(below.hi < 0.0, axis=0) | np.any(above.hi < 0.0, axis=0)
        fine[sl] = np.all(below.lo >= 0.0, axis=0) & np.all(above.lo >= 0.0, axis=0)
    return dead, fine


def _plain_test(robot, poses, lo, hi, owner, limits) -> tuple[np.ndarray, np.ndarray]:
    """On the plain interval enclosures of every margin (no derivatives), per box (M,):
    ``ok``, every margin >= 0 (and both ratios > 0) for every Delta of the box; ``dead``, a
    leg, ratio, force or joint margin < 0 (or a ratio <= 0) for every Delta of the box. The
    rows are the full evaluation's, each bounded as there (forces by the Cramer solve,
    joints by their cosines, each pair's distance below by the separating plane at the
    box's midpoint; a clearance is never the reason a box is dead here)."""
    m, d = lo.shape
    ok, dead = np.zeros(m, dtype=bool), np.zeros(m, dtype=bool)
    for s in range(0, m, _BATCH):
        sl = slice(s, min(m, s + _BATCH))
        q = poses[owner[sl]]
        pts, delta = _box_intervals(q, lo[sl], hi[sl])
        plain = plain_bounds(robot, q, lo[sl], hi[sl])  # compiled, where the kernel is at hand
        legs, det_hex, det_tri = plain or plain_kinematics(robot.geometry, pts, delta)
        below, above = legs - limits.lo[:, None], limits.hi[:, None] - legs
        rh = det_hex / float(robot.det_hex_home)
        rt = det_tri / float(robot.det_tri_home)
        if limits.forces or limits.joint_limits is not None:
            kin = inverse_kinematics(INTERVAL_OPS, robot.geometry, pts, delta)
        mh, mt = rh - limits.eps_hex, rt - limits.eps_tri
        good = np.all(below.lo >= 0.0, axis=0) & np.all(above.lo >= 0.0, axis=0)
        good &= (mh.lo >= 0.0) & (rh.lo > 0.0) & (mt.lo >= 0.0) & (rt.lo > 0.0)
        bad = np.any(below.hi < 0.0, axis=0) | np.any(above.hi < 0.0, axis=0)
        bad |= (mh.hi < 0.0) | (rh.hi <= 0.0) | (mt.hi < 0.0) | (rt.hi <= 0.0)
        if limits.forces:
            f_lo, f_hi = _force_margins(force_enclosure(robot, kin, pts, limits.load), limits)
            good &= np.all(f_lo >= 0.0, axis=0)  # a nan bound (no information) proves nothing
            bad |= np.any(f_hi < 0.0, axis=0)
        if limits.joint_limits is not None:
            c = joint_cosines(robot, kin, INTERVAL_OPS)
            good &= np.all(down(c.lo - cos_limits(limits.joint_limits)[:, None]) >= 0.0, axis=0)
            cos_below = cos_limits_below(limits.joint_limits)[:, None]
            bad |= np.any(up(c.hi - cos_below) < 0.0, axis=0)
        good &= ~bad
        if limits.clearance is not None and good.any():  # only where all else holds
            idx = np.flatnonzero(good)
            sub_pts = tuple(Interval.point(x.lo[idx].copy()) for x in pts)
            if d == 1:
                x = Interval(delta[0].lo[idx].copy(), delta[0].hi[idx].copy())
                sub_delta = (x, x, x)
            else:
                sub_delta = tuple(Interval(x.lo[idx].copy(), x.hi[idx].copy()) for x in delta)
            sub = inverse_kinematics(INTERVAL_OPS, robot.geometry, sub_pts, sub_delta)
            mid_pose = tuple(x.lo for x in sub_pts)
            mid_delta = tuple(0.5 * x.lo + 0.5 * x.hi for x in sub_delta)
            n = closest_directions(robot, mid_pose, mid_delta)[0]
            corners = corner_projections(robot, sub, INTERVAL_OPS, n)
            gap = down(distance_lower(corners, norm_up(n)) - limits.clearance)
            good[idx] = np.all(gap >= 0.0, axis=0)
        ok[sl], dead[sl] = good, bad
    return ok, dead
