"""The margins' bounds over boxes of split factors Delta at one fixed pose, and how a box is
cut: shared by the Delta set (:mod:`hybrid_opt.certify._delta_set`) and the sign argument
(:mod:`hybrid_opt.certify._sign_proof`).

A box is a scalar Delta interval (d = 1, the same value for z, alpha and beta) or a box of
the three (d = 3); the pose (mm, rad) is exact. Each margin is bounded by the centred form in
Delta, ``g(m) + g'(X) [-r, r]`` intersected with ``g(X)``, and a box left undecided is cut
along the side that most widens the margins still undecided.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hybrid_opt.certify._joint_rows import (
    closest_directions,
    corner_projections,
    cos_limits,
    cos_limits_below,
    distance_lower,
    distance_upper_over,
    joint_cosines,
    norm_up,
)
from hybrid_opt.certify._margins import (
    _centred,
    _force_margins,
    _margins,
    _raw,
    force_enclosure,
    kinematics_enclosure,
)
from hybrid_opt.errors import InputError
from hybrid_opt.kinematics import DUAL_OPS, INTERVAL_OPS, Dual, Interval, down, up

__all__: list[str] = []  # the Delta proofs' shared helpers, nothing public


def _scope(bounds: np.ndarray, per_freedom: bool) -> str:
    """``scalar Delta in [0, 1]`` or ``per-freedom Delta in [0, 1] x [0, 1] x [0, 1] (z, alpha,
    beta)``."""
    if not per_freedom:
        return f"scalar Delta in [{bounds[0, 0]:g}, {bounds[0, 1]:g}]"
    box = " x ".join(f"[{lo:g}, {hi:g}]" for lo, hi in bounds)
    return f"per-freedom Delta in {box} (z, alpha, beta)"


def _pose_points(pose) -> tuple:
    p = np.asarray(pose, dtype=float).reshape(6)
    if not np.all(np.isfinite(p)):
        raise InputError("the pose must be finite")
    return tuple(Interval.point(p[k : k + 1]) for k in range(6))


def _delta_bounds(delta_bounds, per_freedom: bool) -> np.ndarray:
    b = np.asarray(delta_bounds, dtype=float)
    d = 3 if per_freedom else 1
    if b.shape == (2,):
        b = np.repeat(b[None, :], d, axis=0)
    if b.shape != (d, 2) or not np.all(b[:, 0] <= b[:, 1]) or not np.all(np.isfinite(b)):
        raise InputError(f"delta_bounds must be (lo, hi) or shape ({d}, 2) with lo <= hi")
    return b


@dataclass
class _DeltaBatch:
    """Bounds over M Delta boxes (d = 1 or 3 freedoms)."""

    margins: Interval  # (20 or 39, M) centred enclosures of the margins over the boxes
    rh: Interval  # (M,) ratios over the boxes
    rt: Interval
    rh_mid: Interval  # (M,) ratios at the midpoints
    rt_mid: Interval
    smear: np.ndarray  # (20 or 39, M, d) max |d margin / d Delta_j| * width_j
    mid: np.ndarray  # (M, d)


def _evaluate_deltas(robot, pose_pts: tuple, lo: np.ndarray, hi: np.ndarray, limits) -> _DeltaBatch:
    """Centred enclosures of the margins over the Delta boxes ``[lo, hi]`` (M, d)."""
    m, d = lo.shape
    mid = np.minimum(np.maximum(0.5 * lo + 0.5 * hi, lo), hi)
    radius = up(np.maximum(mid - lo, hi - mid))  # (M, d)
    if d == 1:
        dp = Interval.point(mid[:, 0])
        delta_p = (dp, dp, dp)
        one = np.ones((m, 1))
        dd = Dual(_raw(lo[:, 0].copy(), hi[:, 0].copy()), _raw(one, one))
        delta_d = (dd, dd, dd)
    else:
        delta_p = tuple(Interval.point(mid[:, j].copy()) for j in range(3))
        eye = np.eye(3)
        delta_d = tuple(
            Dual(
                _raw(lo[:, j].copy(), hi[:, j].copy()),
                _raw(np.tile(eye[j], (m, 1)), np.tile(eye[j], (m, 1))),
            )
            for j in range(3)
        )
    kin_p, legs_p, rh_p, rt_p = kinematics_enclosure(robot, pose_pts, delta_p)
    kin_d, legs_d, rh_d, rt_d = kinematics_enclosure(robot, pose_pts, delta_d, DUAL_OPS)
    legs = _centred(legs_p, legs_d, radius)
    rh = _centred(rh_p, rh_d, radius)
    rt = _centred(rt_p, rt_d, radius)
    width = hi - lo
    leg_smear = legs_d.der.mag() * width[None]
    margins = _margins(legs, rh, rt, limits)
    with np.errstate(invalid="ignore"):
        parts = [
            leg_smear,
            leg_smear,
            (rh_d.der.mag() * width)[None],
            (rt_d.der.mag() * width)[None],
        ]
        groups = limits.groups()
        if groups:
            # row 20 (the offset of a path) is always met at one pose; then the optional
            # groups (forces, joint angles, clearance), 18 rows each
            los, his = [margins.lo, np.full((1, m), np.inf)], [margins.hi, np.full((1, m), np.inf)]
            parts.append(np.zeros((1, m, d)))
            for measure in groups:
                g_lo, g_hi, g_smear = _group_rows(
                    measure, robot, limits, kin_p, kin_d, pose_pts, delta_p, delta_d, radius
                )
                los.append(g_lo)
                his.append(g_hi)
                parts.append(g_smear * width[None])
            margins = _raw(np.vstack(los), np.vstack(his))
        smear = np.concatenate(parts)
    return _DeltaBatch(
        margins=margins,
        rh=rh,
        rt=rt,
        rh_mid=rh_p,
        rt_mid=rt_p,
        smear=np.nan_to_num(smear, nan=np.inf),
        mid=mid,
    )


def _group_rows(measure, robot, limits, kin_p, kin_d, pose_pts, delta_p, delta_d, radius):
    """One optional group's 18 rows over the Delta boxes: lower and upper bounds of the
    margins (18, M) and the magnitudes of their derivatives in Delta (18, M, d), from the
    centred form about each box's midpoint."""
    if measure == "force":
        f_p = force_enclosure(robot, kin_p, pose_pts, limits.load)
        f_d = force_enclosure(robot, kin_d, pose_pts, limits.load, DUAL_OPS)
        lo, hi = _force_margins(_centred(f_p, f_d, radius), limits)
        der = f_d.der.mag()
        return lo, hi, np.concatenate([der, der])
    if measure == "joint_angle":
        cosl = cos_limits(limits.joint_limits)[:, None]  # above cos(max): for lower bounds
        cosl_below = cos_limits_below(limits.joint_limits)[:, None]  # for upper bounds
        c_d = joint_cosines(robot, kin_d, DUAL_OPS)
        c = _centred(joint_cosines(robot, kin_p, INTERVAL_OPS), c_d, radius)
        return down(c.lo - cosl), up(c.hi - cosl_below), c_d.der.mag()
    # clearance: the separating plane of each pair's closest points at the boxes' midpoints
    mid_pose = tuple(0.5 * x.lo + 0.5 * x.hi for x in pose_pts)
    mid_delta = tuple(0.5 * x.lo + 0.5 * x.hi for x in delta_p)
    n, s_star, t_star = closest_directions(robot, mid_pose, mid_delta)
    c_p = corner_projections(robot, kin_p, INTERVAL_OPS, n)
    c_d = corner_projections(robot, kin_d, DUAL_OPS, n)
    cen, der = [], None
    for p, q in zip(c_p, c_d, strict=True):
        if isinstance(q, Dual):
            cen.append(_centred(p, q, radius))
            mag = q.der.mag()
            der = mag if der is None else np.maximum(der, mag)
        else:
            cen.append(p)
    lo = down(distance_lower(cen, norm_up(n)) - limits.clearance)
    # an upper bound over the whole box (a box is proven inadmissible on it)
    hi = up(distance_upper_over(robot, kin_p, kin_d, s_star, t_star, radius) - limits.clearance)
    return lo, hi, der


def _split(lo: np.ndarray, hi: np.ndarray, dim: np.ndarray, parts: int):
    """Cut each box into ``parts`` equal slices along its side ``dim`` (M,)."""
    rows = np.arange(len(lo))
    a, b = lo[rows, dim], hi[rows, dim]
    t = np.linspace(0.0, 1.0, parts + 1)
    cuts = a[:, None] + (b - a)[:, None] * t[None, :]
    cuts[:, 0], cuts[:, -1] = a, b
    cuts = np.maximum.accumulate(np.clip(cuts, a[:, None], b[:, None]), axis=1)
    new_lo = np.repeat(lo, parts, axis=0)
    new_hi = np.repeat(hi, parts, axis=0)
    r = np.arange(len(new_lo))
    dd = np.repeat(dim, parts)
    new_lo[r, dd] = cuts[:, :-1].ravel()
    new_hi[r, dd] = cuts[:, 1:].ravel()
    keep = new_hi[r, dd] > new_lo[r, dd]
    return new_lo[keep], new_hi[keep]


def _split_dim(batch: _DeltaBatch, undecided_rows: np.ndarray, lo, hi, resolution: float):
    """The side to cut for each box: the one that contributes most to the width of the
    margins still undecided (each row's smear normalised over the sides), among the sides
    wider than ``resolution``; -1 where no side is wider."""
    width = hi - lo
    sm = batch.smear  # (20, M, d)
    with np.errstate(over="ignore", invalid="ignore"):  # a force bound of ~1e308: no guide
        norm = sm / (np.sum(sm, axis=2, keepdims=True) + 1e-300)
    norm = np.where(np.isfinite(norm), norm, 1.0)
    score = np.sum(norm * undecided_rows[:, :, None], axis=0)
    # a side on which no undecided margin depends is never cut (a Delta of a freedom the
    # pose does not use, e.g. Delta_alpha at alpha = 0)
    score = np.where((width > resolution) & (score > 1e-6), score, -np.inf)
    dim = np.argmax(score, axis=1)
    return np.where(np.isfinite(score[np.arange(len(dim)), dim]), dim, -1)


#: boxes a box is cut into per step: a scalar Delta 64 slices, a per-freedom box 4 slices of
#: its most influential side (fewer, larger vectorised steps than bisection)
_PARTS = {1: 64, 3: 4}


def _budget(bounds: np.ndarray, max_boxes: int | None) -> int:
    if max_boxes is None:
        return 20_000
    if max_boxes < 1:
        raise InputError("max_boxes must be >= 1")
    return int(max_boxes)


def _resolution(bounds: np.ndarray, resolution: float | None) -> float:
    span = float(np.max(bounds[:, 1] - bounds[:, 0]))
    if resolution is None:
        resolution = span * (1e-6 if bounds.shape[0] == 1 else 1e-4)
    if not resolution > 0:
        raise InputError("resolution must be > 0")
    return float(resolution)
