"""Proofs, in interval arithmetic, that a path is singularity-free on the continuum of u, and
which split factors Delta make an end pose singularity-free.

Both rest on the one model definition (:func:`hybrid_opt.kinematics.inverse_kinematics`)
evaluated on intervals and interval duals (:mod:`hybrid_opt.kinematics._intervals`), with outward
rounding everywhere; ``det H`` is the model's division-free Laplace expansion (an LU-based
interval determinant breaks down as soon as a pivot interval contains 0).

The singularity-free condition (MODEL.md, paper eq. 14 with margins) is that every *margin*
is >= 0:

- ``stroke``: ``l_k - lo_k`` and ``hi_k - l_k`` for the nine legs (mm; ``lo``/``hi`` are the
  leg limits with the stroke margin already applied);
- ``det_hex_ratio``: ``det_hex_ratio - eps_hex``; ``det_tri_ratio``: ``det_tri_ratio -
  eps_tri`` (and both ratios > 0, home's sign: implied by ``ratio >= eps`` when ``eps > 0``,
  proven separately when ``eps <= 0``);
- ``offset``: ``max_offset - |offset|`` (mm), for paths.

:func:`prove_path`
    For each interval U of u, with midpoint m and radius r, every quantity g (a leg, a
    determinant, an offset component) is bounded by the centred (mean-value) form
    ``g(U) within g(m) + g'(U) [-r, r]``: ``g(m)`` is evaluated in interval arithmetic at the
    point (rounding included), ``g'(U)`` by the interval dual over the box ``(q(U), q'(U))``,
    and the result is intersected with the plain interval evaluation over the box (the
    dual's value part). Intervals whose lower bounds are not all >= 0 are bisected, all of one
    depth at once (two bisection levels per vectorised step), up to ``max_depth`` levels. An
    interval whose midpoint is *proven* to break the condition (the upper bound of a margin
    there < 0) is a proven violation, not merely unproven.
:func:`delta_admissible_set`
    Branch and bound over Delta at a fixed pose (1-D for a scalar Delta, the 3-D box for a
    per-freedom one), with the same centred form in Delta: boxes proven admissible (every
    Delta inside is singularity-free), proven inadmissible (one margin < 0 on the whole box,
    named), and undecided leftovers at the resolution limit.
:func:`prove_ratio_negative`
    The sign argument: ``det_hex_ratio`` (or ``det_tri_ratio``) < 0 for every Delta of the
    set, proven box by box, or a Delta where it is proven positive.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from hybrid_opt.errors import InputError
from hybrid_opt.kinematics import (
    DUAL_OPS,
    INTERVAL_OPS,
    Dual,
    Interval,
    check_float_environment,
    down,
    intersect_lower,
    intersect_upper,
    inverse_kinematics,
    up,
)
from hybrid_opt.paths import PathEnclosure

__all__ = [
    "MEASURES",
    "DeltaSet",
    "PathProof",
    "SignProof",
    "UnprovenSpot",
    "delta_admissible_set",
    "model_enclosure",
    "prove_path",
    "prove_ratio_negative",
]

#: the measures of the singularity-free condition, in the order of the margin arrays
MEASURES = ("stroke_min", "stroke_max", "det_hex_ratio", "det_tri_ratio", "offset")

# rows of a margin array: 0-8 legs 1-9 above their lower limit, 9-17 below their upper limit,
# 18 det_hex_ratio - eps_hex, 19 det_tri_ratio - eps_tri (and 20 max_offset - |offset|)
_HEX, _TRI, _OFF = 18, 19, 20


def _row_name(row: int) -> tuple[str, int | None]:
    if row < 9:
        return "stroke_min", row + 1
    if row < 18:
        return "stroke_max", row - 8
    return MEASURES[row - 16], None


# --- the model on intervals ------------------------------------------------------------------


def _stack(parts: list):
    """Concatenate Intervals or Duals along the first axis (the legs)."""
    if isinstance(parts[0], Dual):
        return Dual(_stack([p.val for p in parts]), _stack([p.der for p in parts]))
    return Interval(
        np.concatenate([np.broadcast_to(p.lo, p.shape) for p in parts]),
        np.concatenate([np.broadcast_to(p.hi, p.shape) for p in parts]),
    )


def model_enclosure(robot, pose: tuple, delta: tuple, ops=INTERVAL_OPS):
    """The nine legs and both ratios of the model on intervals (or duals).

    Parameters
    ----------
    robot : Robot-like
        Has ``geometry``, ``det_hex_home`` and ``det_tri_home``.
    pose : tuple of 6 Interval or Dual, each shape (M,)
        x, y, z (mm), alpha, beta, gamma (rad). Never pass one object for two quantities
        that may differ (``x * x`` of one object is evaluated as a square).
    delta : tuple of 3 Interval or Dual, shape (M,)
        Delta for z, alpha, beta (one object three times for a scalar Delta).
    ops : Ops
        :data:`~hybrid_opt.kinematics.INTERVAL_OPS` or :data:`~hybrid_opt.kinematics.DUAL_OPS`.

    Returns
    -------
    legs : Interval or Dual, shape (9, M)
        mm.
    det_hex_ratio, det_tri_ratio : Interval or Dual, shape (M,)
        ``det / det(home)``.
    """
    kin = inverse_kinematics(ops, robot.geometry, pose, delta)
    legs = _stack([kin.hex_legs, kin.tri_legs])
    rh = kin.det_hex() / float(robot.det_hex_home)
    rt = kin.det_tri() / float(robot.det_tri_home)
    return legs, rh, rt


def _spread(der: Interval, radius: np.ndarray) -> np.ndarray:
    """``sum_j max|der_j| r_j`` rounded up; der has a trailing axis p, radius shape (..., p)."""
    mag = der.mag()
    out = up(mag[..., 0] * radius[..., 0])
    for j in range(1, mag.shape[-1]):
        out = up(out + up(mag[..., j] * radius[..., j]))
    return out


def _centred(point: Interval, box: Dual, radius: np.ndarray) -> Interval:
    """``g(m) + g'(X) [-r, r]`` intersected with the plain enclosure ``g(X)``.

    A ``nan`` bound (0 * inf) is no information: the other bound is kept.
    """
    s = _spread(box.der, radius)
    lo = intersect_lower(down(point.lo - s), box.val.lo)
    hi = intersect_upper(up(point.hi + s), box.val.hi)
    return _raw(lo, hi)


def _raw(lo: np.ndarray, hi: np.ndarray) -> Interval:
    out = object.__new__(Interval)
    out.lo = lo
    out.hi = hi
    return out


def _margins(legs: Interval, rh: Interval, rt: Interval, limits: _Limits) -> Interval:
    """The 20 margins (rows, see ``_HEX``) of legs (9, M) and ratios (M,)."""
    below = legs - limits.lo[:, None]
    above = limits.hi[:, None] - legs
    mh = rh - limits.eps_hex
    mt = rt - limits.eps_tri
    return _raw(
        np.concatenate([below.lo, above.lo, mh.lo[None], mt.lo[None]]),
        np.concatenate([below.hi, above.hi, mh.hi[None], mt.hi[None]]),
    )


@dataclass(frozen=True)
class _Limits:
    lo: np.ndarray
    hi: np.ndarray
    eps_hex: float
    eps_tri: float
    max_offset: float

    @staticmethod
    def make(lo_legs, hi_legs, eps_hex, eps_tri, max_offset=np.inf) -> _Limits:
        lo = np.broadcast_to(np.asarray(lo_legs, dtype=float), (9,)).copy()
        hi = np.broadcast_to(np.asarray(hi_legs, dtype=float), (9,)).copy()
        vals = [float(eps_hex), float(eps_tri), float(max_offset)]
        if np.any(np.isnan(lo)) or np.any(np.isnan(hi)) or any(np.isnan(v) for v in vals):
            raise InputError("limits must not be nan")
        return _Limits(lo, hi, vals[0], vals[1], vals[2])


# --- the path proof --------------------------------------------------------------------------


@dataclass(frozen=True)
class UnprovenSpot:
    """A part of the path where the condition is not proven.

    Attributes
    ----------
    u_lo, u_hi : float
        The interval of u (a run of adjacent unproven intervals).
    measure : str
        One of :data:`MEASURES`.
    leg : int or None
        Leg 1..9 for a stroke measure.
    lower_bound : float
        The smallest proven lower bound of the margin on the run (mm or ratio; < 0, or a
        ratio not proven positive).
    violated : bool
        True when the condition is *proven broken* at ``u_violated`` (an upper bound of the
        margin there < 0): not merely unproven.
    u_violated : float or None
    upper_bound : float or None
        At ``u_violated`` (the worst point found), the upper bound of the margin (< 0).
    points : int
        For a violation, the number of points of the run proven broken.
    """

    u_lo: float
    u_hi: float
    measure: str
    leg: int | None
    lower_bound: float
    violated: bool = False
    u_violated: float | None = None
    upper_bound: float | None = None
    points: int = 0

    def what(self) -> str:
        """``leg 3 stroke (lower limit)``, ``det_hex_ratio``, ``offset``..."""
        if self.measure == "stroke_min":
            return f"leg {self.leg} stroke (lower limit)"
        if self.measure == "stroke_max":
            return f"leg {self.leg} stroke (upper limit)"
        return self.measure

    def describe(self) -> str:
        """``violated at u = 0.4153: leg 3 stroke (lower limit), margin <= -0.0008`` or
        ``unproven: leg 3 stroke (lower limit) on u in [0.4100, 0.4200] (lower bound ...)``."""
        if self.violated:
            where = (
                f" (proven at {self.points} points of u in [{self.u_lo:.4f}, {self.u_hi:.4f}])"
                if self.points > 1
                else ""
            )
            return (
                f"violated at u = {self.u_violated:.6g}: {self.what()}, margin <= "
                f"{self.upper_bound:.4g}{where}"
            )
        return (
            f"unproven: {self.what()} on u in [{self.u_lo:.4f}, {self.u_hi:.4f}] "
            f"(lower bound {self.lower_bound:.4g})"
        )

    def to_dict(self) -> dict:
        return {
            "u_lo": self.u_lo,
            "u_hi": self.u_hi,
            "measure": self.measure,
            "leg": self.leg,
            "lower_bound": self.lower_bound,
            "violated": self.violated,
            "u_violated": self.u_violated,
            "upper_bound": self.upper_bound,
            "points": self.points,
        }


@dataclass(frozen=True)
class PathProof:
    """The outcome of :func:`prove_path`.

    Attributes
    ----------
    proven : bool
        True only if every margin is proven >= 0 (and both ratios > 0) for every u of
        ``u_range``.
    intervals : int
        Intervals of u in the final cover: the starting ones (``u_edges`` cut at the pieces'
        breakpoints) plus one per bisection.
    bisections : int
        Bisections done (an interval cut into quarters counts 3), so ``intervals`` is the
        number of starting intervals plus ``bisections``.
    time_s : float
        Wall time of the proof, s.
    min_lower_bound : dict
        ``stroke`` (mm), ``det_hex_ratio``, ``det_tri_ratio``, ``offset`` (mm): the smallest
        proven lower bound of each margin over the cover (>= 0 when proven); never above the
        true minimum of the margin. ``stroke`` is over the nine legs and both limits.
    unproven : tuple of UnprovenSpot
        Violations first, then unproven runs, in order of u.
    u_range : tuple of float
        The part of [0, 1] the proof covers.
    max_depth : int
        The bisection depth reached.
    """

    proven: bool
    intervals: int
    bisections: int
    time_s: float
    min_lower_bound: dict
    unproven: tuple = ()
    u_range: tuple = (0.0, 1.0)
    max_depth: int = 0

    @property
    def violated(self) -> bool:
        """True when a point of the path is proven to break the condition."""
        return any(s.violated for s in self.unproven)

    def reason(self, limit: int = 3) -> str:
        """Empty when proven; otherwise the first spots, e.g. ``unproven: leg 3 stroke ...``."""
        if self.proven:
            return ""
        parts = [s.describe() for s in self.unproven[:limit]]
        more = len(self.unproven) - limit
        if more > 0:
            parts.append(f"and {more} more")
        return "; ".join(parts)

    def to_dict(self, method: str = "interval_mean_value") -> dict:
        """The ``certificate`` mapping of ``summary.json`` (MODEL.md, proofs issue)."""
        return {
            "method": method,
            "proven": self.proven,
            "intervals": self.intervals,
            "bisections": self.bisections,
            "time_s": self.time_s,
            "min_lower_bound": dict(self.min_lower_bound),
            "unproven": [s.to_dict() for s in self.unproven[:20]],
        }


def _path_inputs(box, scalar_delta: bool) -> list:
    """Model inputs from a PathBox: 6 pose and 3 delta Intervals (M,) (contiguous columns;
    for a scalar Delta one object three times, the same quantity)."""
    lo = np.ascontiguousarray(box.q.lo.T)
    hi = np.ascontiguousarray(box.q.hi.T)
    comps = [_raw(lo[k], hi[k]) for k in range(9)]
    if scalar_delta:
        comps[7] = comps[8] = comps[6]
    return comps


def _path_duals(box, scalar_delta: bool) -> list:
    """Dual model inputs (value and u-derivative, p = 1) from a PathBox."""
    lo, hi = box.q.lo.T, box.q.hi.T
    dlo, dhi = box.dq.lo.T, box.dq.hi.T
    comps = [
        Dual(
            _raw(np.ascontiguousarray(lo[k]), np.ascontiguousarray(hi[k])),
            _raw(np.ascontiguousarray(dlo[k])[:, None], np.ascontiguousarray(dhi[k])[:, None]),
        )
        for k in range(9 if not scalar_delta else 7)
    ]
    if scalar_delta:
        comps += [comps[6], comps[6]]
    return comps


def _offset_bounds(point: Interval, box: Interval, dbox: Interval, radius: np.ndarray):
    """Upper bound of |offset| over the boxes (centred form per component, intersected with
    the plain one) and lower bound of |offset| at the points, mm, shape (M,)."""
    total_up = np.zeros(point.lo.shape[0])
    total_dn = np.zeros(point.lo.shape[0])
    for k in range(3):
        pk = point[:, k]
        spread = up(dbox[:, k].mag() * radius)
        lo = intersect_lower(down(pk.lo - spread), box[:, k].lo)
        hi = intersect_upper(up(pk.hi + spread), box[:, k].hi)
        mag = np.maximum(np.abs(lo), np.abs(hi))
        total_up = up(total_up + up(mag * mag))
        mig = np.where((pk.lo <= 0) & (pk.hi >= 0), 0.0, np.minimum(np.abs(pk.lo), np.abs(pk.hi)))
        total_dn = np.maximum(down(total_dn + down(mig * mig)), 0.0)
    return up(np.sqrt(total_up)), np.maximum(down(np.sqrt(total_dn)), 0.0)


@dataclass
class _Batch:
    """Bounds of one batch of intervals of u (arrays over the batch)."""

    lower: np.ndarray  # (21, M) lower bounds of the margins over the intervals
    upper_mid: np.ndarray  # (21, M) upper bounds of the margins at the midpoints
    rh_lo: np.ndarray  # (M,) lower bound of det_hex_ratio over the interval
    rt_lo: np.ndarray
    rh_hi_mid: np.ndarray  # (M,) upper bound of det_hex_ratio at the midpoint
    rt_hi_mid: np.ndarray
    mid: np.ndarray


def _evaluate_path(robot, path: PathEnclosure, limits: _Limits, a, b) -> _Batch:
    mid = 0.5 * a + 0.5 * b
    mid = np.minimum(np.maximum(mid, a), b)
    radius = up(np.maximum(mid - a, b - mid))
    pbox = path.enclose(mid, mid)
    ubox = path.enclose(a, b)
    comps = _path_inputs(pbox, path.scalar_delta)
    legs_p, rh_p, rt_p = model_enclosure(robot, tuple(comps[:6]), tuple(comps[6:]))
    duals = _path_duals(ubox, path.scalar_delta)
    legs_d, rh_d, rt_d = model_enclosure(robot, tuple(duals[:6]), tuple(duals[6:]), DUAL_OPS)
    r = radius[:, None]
    legs = _centred(legs_p, legs_d, r)
    rh = _centred(rh_p, rh_d, r)
    rt = _centred(rt_p, rt_d, r)
    m_box = _margins(legs, rh, rt, limits)
    m_pt = _margins(legs_p, rh_p, rt_p, limits)
    off_up, off_dn_mid = _offset_bounds(pbox.offset, ubox.offset, ubox.doffset, radius)
    if np.isfinite(limits.max_offset):
        off_lower = down(limits.max_offset - off_up)
        off_upper_mid = up(limits.max_offset - off_dn_mid)
    else:  # no bound on the offset
        off_lower = off_upper_mid = np.full(len(a), np.inf)
    return _Batch(
        lower=np.vstack([m_box.lo, off_lower[None]]),
        upper_mid=np.vstack([m_pt.hi, off_upper_mid[None]]),
        rh_lo=rh.lo,
        rt_lo=rt.lo,
        rh_hi_mid=rh_p.hi,
        rt_hi_mid=rt_p.hi,
        mid=mid,
    )


def _failing(batch: _Batch) -> np.ndarray:
    """(21, M) rows whose margin is not proven >= 0 (ratio rows: or ratio not proven > 0);
    ``nan`` bounds (no information) fail."""
    fail = ~(batch.lower >= 0.0)
    fail[_HEX] |= ~(batch.rh_lo > 0.0)
    fail[_TRI] |= ~(batch.rt_lo > 0.0)
    return fail


def _broken_mid(batch: _Batch) -> np.ndarray:
    """(21, M) rows proven broken at the midpoint (upper bound < 0; ratio <= 0)."""
    broken = batch.upper_mid < 0.0
    broken[_HEX] |= batch.rh_hi_mid <= 0.0
    broken[_TRI] |= batch.rt_hi_mid <= 0.0
    return broken


def _check_edges(u_edges) -> np.ndarray:
    e = np.asarray(u_edges, dtype=float)
    if e.ndim != 1 or len(e) < 2 or not np.all(np.diff(e) > 0):
        raise InputError("u_edges must be increasing, shape (K + 1,), K >= 1")
    if e[0] < 0.0 or e[-1] > 1.0:
        raise InputError("u_edges must lie in [0, 1]")
    return e


def prove_path(
    robot,
    path: PathEnclosure,
    u_edges,
    *,
    lo_legs,
    hi_legs,
    eps_hex: float,
    eps_tri: float,
    max_offset: float = np.inf,
    max_depth: int = 12,
    probe_points: int = 9,
) -> PathProof:
    """Prove a path singularity-free for every u in ``[u_edges[0], u_edges[-1]]``.

    Parameters
    ----------
    robot : Robot-like
        ``geometry``, ``det_hex_home``, ``det_tri_home``.
    path : PathEnclosure
        The path (nominal start/goal, offset piece, Delta piece).
    u_edges : array_like, shape (K + 1,)
        Increasing edges of the K starting intervals, e.g. ``np.linspace(0, 1, 1001)`` (10
        per sample interval of 101 samples). The breakpoints of the path's pieces are added,
        so that each interval lies within one polynomial piece (the mean-value form needs a
        smooth function on the interval).
    lo_legs, hi_legs : array_like, shape (9,) or float
        Leg limits with the stroke margin applied, mm: ``leg_min + stroke``, ``leg_max -
        stroke``.
    eps_hex, eps_tri : float
        Margins of ``det_hex_ratio`` and ``det_tri_ratio``.
    max_offset : float
        Bound of ``|offset|``, mm (``inf``: none).
    max_depth : int
        Bisection levels of a starting interval at most (its parts shrink to
        ``2**-max_depth`` of it); two levels are done per vectorised step.
    probe_points : int
        Points of each interval left unproven at which the condition is evaluated (in
        interval arithmetic) to tell a proven violation from a failure to prove.

    Returns
    -------
    PathProof
    """
    t0 = time.perf_counter()
    check_float_environment()
    limits = _Limits.make(lo_legs, hi_legs, eps_hex, eps_tri, max_offset)
    edges = _check_edges(u_edges)
    # cut at the pieces' breakpoints: every interval within one polynomial piece
    bp = path.breakpoints
    bp = bp[(bp > edges[0]) & (bp < edges[-1])]
    if len(bp):
        edges = np.union1d(edges, bp)
    a, b = edges[:-1].copy(), edges[1:].copy()
    leaves_a, leaves_b, leaves_lower, leaves_fail, leaves_broken, leaves_mid = (
        [],
        [],
        [],
        [],
        [],
        [],
    )
    bisections = 0
    depth = 0
    while len(a):
        batch = _evaluate_path(robot, path, limits, a, b)
        fail = _failing(batch)
        broken = _broken_mid(batch)
        unproven = fail.any(axis=0)
        stop = ~unproven | broken.any(axis=0) | (depth >= max_depth)
        mid = batch.mid
        stop |= (mid <= a) | (mid >= b)  # cannot be split further
        lower = batch.lower.copy()
        # a ratio row whose ratio is not proven > 0 has no lower bound >= 0 to report
        lower[_HEX] = np.where(batch.rh_lo > 0.0, lower[_HEX], np.minimum(lower[_HEX], 0.0))
        lower[_TRI] = np.where(batch.rt_lo > 0.0, lower[_TRI], np.minimum(lower[_TRI], 0.0))
        leaves_a.append(a[stop])
        leaves_b.append(b[stop])
        leaves_lower.append(lower[:, stop])
        leaves_fail.append(fail[:, stop])
        leaves_broken.append(broken[:, stop])
        leaves_mid.append(mid[stop])
        go = ~stop
        if not go.any():
            break
        # cut each interval left into 4 (two bisection levels in one vectorised step: the
        # fixed cost of an evaluation is paid half as often) or, for the last level, into 2
        levels = 2 if max_depth - depth >= 2 else 1
        a, b = _cut(a[go], b[go], mid[go], levels)
        bisections += int(np.count_nonzero(go)) * (2**levels - 1)
        depth += levels
    la = np.concatenate(leaves_a)
    lb = np.concatenate(leaves_b)
    lower = np.concatenate(leaves_lower, axis=1)
    fail = np.concatenate(leaves_fail, axis=1)
    broken = np.concatenate(leaves_broken, axis=1)
    lmid = np.concatenate(leaves_mid)
    order = np.argsort(la, kind="stable")
    la, lb, lower, fail, broken, lmid = (
        la[order],
        lb[order],
        lower[:, order],
        fail[:, order],
        broken[:, order],
        lmid[order],
    )
    lower = np.where(np.isnan(lower), -np.inf, lower)
    unproven_leaf = fail.any(axis=0)
    spots = _spots(robot, path, limits, la, lb, lower, fail, broken, lmid, probe_points)
    stroke = float(np.min(lower[:18]))
    mlb = {
        "stroke": stroke,
        "det_hex_ratio": float(np.min(lower[_HEX])),
        "det_tri_ratio": float(np.min(lower[_TRI])),
        "offset": float(np.min(lower[_OFF])),
    }
    return PathProof(
        proven=not bool(unproven_leaf.any()),
        intervals=len(la),
        bisections=bisections,
        time_s=time.perf_counter() - t0,
        min_lower_bound=mlb,
        unproven=tuple(spots),
        u_range=(float(edges[0]), float(edges[-1])),
        max_depth=depth,
    )


def _cut(a: np.ndarray, b: np.ndarray, mid: np.ndarray, levels: int):
    """Bisect intervals [a, mid, b] once (``levels = 1``) or twice (into quarters)."""
    if levels == 1:
        return np.concatenate([a, mid]), np.concatenate([mid, b])
    q1 = np.minimum(np.maximum(0.5 * a + 0.5 * mid, a), mid)
    q3 = np.minimum(np.maximum(0.5 * mid + 0.5 * b, mid), b)
    return np.concatenate([a, q1, mid, q3]), np.concatenate([q1, mid, q3, b])


def _runs(idx: np.ndarray, la: np.ndarray, lb: np.ndarray) -> list[np.ndarray]:
    """Split sorted leaf indices into runs of adjacent leaves (one's end is the next's start)."""
    if len(idx) == 0:
        return []
    cut = np.flatnonzero(la[idx[1:]] != lb[idx[:-1]]) + 1
    return np.split(idx, cut)


def _spots(robot, path, limits, la, lb, lower, fail, broken, lmid, probe_points):
    """Proven violations and unproven runs from the leaves (sorted by u)."""
    bad = np.flatnonzero(fail.any(axis=0))
    if len(bad) == 0:
        return []
    n_rows = fail.shape[0]
    # where each leaf is proven broken: its midpoint (probed during the bisection) or, for
    # the others, one of ``probe_points`` points probed now
    viol_u = np.full(len(la), np.nan)
    viol_rows = np.zeros((n_rows, len(la)), dtype=bool)
    at_mid = bad[broken[:, bad].any(axis=0)]
    viol_u[at_mid] = lmid[at_mid]
    viol_rows[:, at_mid] = broken[:, at_mid]
    todo = bad[~broken[:, bad].any(axis=0)][:2000]
    if len(todo) and probe_points > 0:
        t = np.linspace(0.0, 1.0, probe_points)
        pts = la[todo, None] + (lb[todo] - la[todo])[:, None] * t[None, :]
        pts = np.clip(pts, la[todo, None], lb[todo, None]).ravel()
        owner = np.repeat(todo, probe_points)
        br = _broken_mid(_evaluate_path(robot, path, limits, pts, pts))
        for j in np.flatnonzero(br.any(axis=0))[::-1]:  # the first hit of a leaf wins
            viol_u[owner[j]] = pts[j]
            viol_rows[:, owner[j]] = br[:, j]
    violated = np.flatnonzero(~np.isnan(viol_u))
    upper = np.full((n_rows, len(la)), np.nan)
    if len(violated):
        pts = viol_u[violated]
        upper[:, violated] = _evaluate_path(robot, path, limits, pts, pts).upper_mid

    def runs_of(mask, extra=None) -> list[UnprovenSpot]:
        """One spot per run of adjacent leaves of each row's ``mask``; ``extra(row, run)``:
        the violated spot's own fields."""
        out = []
        for row in range(n_rows):
            measure, leg = _row_name(row)
            for run in _runs(np.flatnonzero(mask[row]), la, lb):
                out.append(
                    UnprovenSpot(
                        float(la[run[0]]),
                        float(lb[run[-1]]),
                        measure,
                        leg,
                        float(np.min(lower[row, run])),
                        **(extra(row, run) if extra else {}),
                    )
                )
        return out

    def proven_broken(row, run) -> dict:
        worst = run[np.argmin(upper[row, run])]
        return {
            "violated": True,
            "u_violated": float(viol_u[worst]),
            "upper_bound": float(upper[row, worst]),
            "points": len(run),
        }

    spots = runs_of(viol_rows, proven_broken)
    # runs of adjacent unproven leaves per failing row, leaves proven broken left out
    runs = runs_of(fail & np.isnan(viol_u)[None, :])
    spots.sort(key=lambda s: (s.u_lo, s.measure, s.leg or 0))
    runs.sort(key=lambda s: (s.u_lo, s.measure, s.leg or 0))
    return spots + runs


# --- Delta at an end pose --------------------------------------------------------------------


@dataclass(frozen=True)
class DeltaSet:
    """The split factors that make one pose singularity-free, proven box by box.

    Boxes have shape (K, d, 2): ``[..., 0]`` the lower and ``[..., 1]`` the upper end, with
    d = 1 (a scalar Delta: the same value for z, alpha and beta) or 3 (z, alpha, beta).

    Attributes
    ----------
    per_freedom : bool
    bounds : np.ndarray, shape (d, 2)
        The Delta set searched (``delta_bounds``).
    admissible : np.ndarray, shape (K, d, 2)
        Proven: every Delta in these boxes is singularity-free. Adjacent 1-D intervals are
        merged.
    inadmissible : np.ndarray, shape (K, d, 2)
        Proven: no Delta in these boxes is singularity-free.
    excluded_by : tuple of (str, int or None)
        For each inadmissible box, the measure (and leg) proven broken on all of it.
    undecided : np.ndarray, shape (K, d, 2)
        Left at the resolution limit or the box budget: neither proven.
    boxes : int
        Boxes evaluated.
    time_s : float
    """

    per_freedom: bool
    bounds: np.ndarray
    admissible: np.ndarray
    inadmissible: np.ndarray
    excluded_by: tuple
    undecided: np.ndarray
    boxes: int
    time_s: float

    @property
    def proven_empty(self) -> bool:
        """True when every part of the set is proven inadmissible."""
        return len(self.admissible) == 0 and len(self.undecided) == 0

    @property
    def feasible(self) -> bool:
        """True when some Delta is proven admissible."""
        return len(self.admissible) > 0

    def measure(self, which: str = "admissible") -> float:
        """Total length (d = 1) or volume (d = 3) of ``admissible``, ``inadmissible`` or
        ``undecided``."""
        boxes = getattr(self, which)
        if len(boxes) == 0:
            return 0.0
        return float(np.sum(np.prod(boxes[..., 1] - boxes[..., 0], axis=1)))

    def exclusion_summary(self) -> dict:
        """Share of the searched set each measure excludes, e.g. ``{"leg 7 below its stroke
        limit": 0.62, ...}`` (fractions of the total length or volume)."""
        total = float(np.prod(self.bounds[:, 1] - self.bounds[:, 0]))
        out: dict[str, float] = {}
        if len(self.inadmissible) == 0:
            return out
        sizes = np.prod(self.inadmissible[..., 1] - self.inadmissible[..., 0], axis=1)
        for (measure, leg), size in zip(self.excluded_by, sizes, strict=True):
            key = _describe_measure(measure, leg)
            out[key] = out.get(key, 0.0) + float(size) / total if total > 0 else 1.0
        return dict(sorted(out.items(), key=lambda kv: -kv[1]))

    def reason(self) -> str:
        """Why no Delta works, with its scope, e.g. ``breaks the singularity-free condition
        for every scalar Delta in [0, 1] (proven): leg 7 below its stroke limit on 50.1 %,
        ...``; what is left undecided when not proven; empty when feasible."""
        if self.feasible:
            return ""
        scope = _scope(self.bounds, self.per_freedom)
        parts = ", ".join(f"{k} on {100 * v:.1f} %" for k, v in self.exclusion_summary().items())
        if self.proven_empty:
            return f"breaks the singularity-free condition for every {scope} (proven): {parts}"
        total = float(np.prod(self.bounds[:, 1] - self.bounds[:, 0]))
        share = self.measure("undecided") / total if total > 0 else 1.0
        return (
            f"no {scope} proven singularity-free; excluded: {parts or 'none'}; undecided: "
            f"{100 * share:.2g} % of the set (resolution or box budget reached)"
        )

    def nearest(self, delta) -> np.ndarray | None:
        """The proven-admissible Delta nearest to ``delta`` (shape (d,)), or None."""
        if not self.feasible:
            return None
        d = np.broadcast_to(np.asarray(delta, dtype=float), (self.bounds.shape[0],))
        clipped = np.clip(d[None, :], self.admissible[..., 0], self.admissible[..., 1])
        k = int(np.argmin(np.sum((clipped - d[None, :]) ** 2, axis=1)))
        return clipped[k]


def _describe_measure(measure: str, leg) -> str:
    if measure == "stroke_min":
        return f"leg {leg} below its stroke limit"
    if measure == "stroke_max":
        return f"leg {leg} above its stroke limit"
    return f"{measure} below its margin"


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

    margins: Interval  # (20, M) centred enclosures of the margins over the boxes
    rh: Interval  # (M,) ratios over the boxes
    rt: Interval
    rh_mid: Interval  # (M,) ratios at the midpoints
    rt_mid: Interval
    smear: np.ndarray  # (20, M, d) max |d margin / d Delta_j| * width_j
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
    legs_p, rh_p, rt_p = model_enclosure(robot, pose_pts, delta_p)
    legs_d, rh_d, rt_d = model_enclosure(robot, pose_pts, delta_d, DUAL_OPS)
    legs = _centred(legs_p, legs_d, radius)
    rh = _centred(rh_p, rh_d, radius)
    rt = _centred(rt_p, rt_d, radius)
    width = hi - lo
    leg_smear = legs_d.der.mag() * width[None]
    with np.errstate(invalid="ignore"):
        smear = np.concatenate(
            [
                leg_smear,
                leg_smear,
                (rh_d.der.mag() * width)[None],
                (rt_d.der.mag() * width)[None],
            ]
        )
    return _DeltaBatch(
        margins=_margins(legs, rh, rt, limits),
        rh=rh,
        rt=rt,
        rh_mid=rh_p,
        rt_mid=rt_p,
        smear=np.nan_to_num(smear, nan=np.inf),
        mid=mid,
    )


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


def _merge_1d(boxes: np.ndarray) -> np.ndarray:
    if len(boxes) == 0:
        return boxes.reshape(0, 1, 2)
    iv = boxes[:, 0, :]
    iv = iv[np.argsort(iv[:, 0])]
    out = [iv[0].copy()]
    for lo, hi in iv[1:]:
        if lo <= out[-1][1]:
            out[-1][1] = max(out[-1][1], hi)
        else:
            out.append(np.array([lo, hi]))
    return np.array(out)[:, None, :]


def delta_admissible_set(
    robot,
    pose,
    *,
    lo_legs,
    hi_legs,
    eps_hex: float,
    eps_tri: float,
    delta_bounds=(0.0, 1.0),
    per_freedom: bool = False,
    resolution: float | None = None,
    max_boxes: int | None = None,
    stop_when_feasible: bool = False,
) -> DeltaSet:
    """The split factors that make ``pose`` singularity-free, by interval branch and bound.

    Parameters
    ----------
    robot : Robot-like
    pose : array_like, shape (6,)
        The end pose (mm, rad), exact floats.
    lo_legs, hi_legs : array_like, shape (9,) or float
        Leg limits with the stroke margin applied, mm.
    eps_hex, eps_tri : float
        Ratio margins.
    delta_bounds : (lo, hi) or array_like, shape (d, 2)
        The Delta set to search.
    per_freedom : bool
        False: one scalar Delta for z, alpha and beta (1-D search); True: the 3-D box.
    resolution : float, optional
        A side of a box narrower than this is not cut; a box that cannot be cut is left
        undecided. Default ``1e-6`` (1-D) and ``1e-4`` (3-D) of the widest side of
        ``delta_bounds`` (in 3-D the box budget usually ends the search first).
    max_boxes : int, optional
        Budget of boxes to evaluate (default 20,000: about 3 s in 3-D, and far more than a
        1-D search needs); what is left when it runs out is undecided.
    stop_when_feasible : bool
        Stop at the first step that proves some box admissible (the rest is then left
        undecided): enough to know an end is feasible, and much cheaper in 3-D.

    Returns
    -------
    DeltaSet
        Every box proven admissible is singularity-free for each of its Deltas; every box
        proven inadmissible breaks one named margin for each of its Deltas; so a narrow
        admissible window can be missed only into ``undecided``, never proven away.
    """
    t0 = time.perf_counter()
    check_float_environment()
    limits = _Limits.make(lo_legs, hi_legs, eps_hex, eps_tri)
    bounds = _delta_bounds(delta_bounds, per_freedom)
    d = bounds.shape[0]
    resolution = _resolution(bounds, resolution)
    max_boxes = _budget(bounds, max_boxes)
    pose_pts = _pose_points(pose)
    lo, hi = bounds[None, :, 0].copy(), bounds[None, :, 1].copy()
    adm, inadm, why, und = [], [], [], []
    evaluated = 0
    while len(lo):
        if evaluated + len(lo) > max_boxes:
            und.append(np.stack([lo, hi], axis=-1))
            break
        evaluated += len(lo)
        batch = _evaluate_deltas(robot, pose_pts, lo, hi, limits)
        mg = batch.margins
        good_rows = mg.lo >= 0.0
        good_rows[_HEX] &= batch.rh.lo > 0.0
        good_rows[_TRI] &= batch.rt.lo > 0.0
        ok = np.all(good_rows, axis=0)
        dead_rows = mg.hi < 0.0
        dead_rows[_HEX] |= batch.rh.hi <= 0.0
        dead_rows[_TRI] |= batch.rt.hi <= 0.0
        dead = dead_rows.any(axis=0) & ~ok
        boxes = np.stack([lo, hi], axis=-1)
        adm.append(boxes[ok])
        inadm.append(boxes[dead])
        for j in np.flatnonzero(dead):
            # the row that excludes the box by the widest margin
            rows = np.flatnonzero(dead_rows[:, j])
            why.append(_row_name(int(rows[np.argmin(mg.hi[rows, j])])))
        rest = ~(ok | dead)
        dim = _split_dim(batch, ~good_rows, lo, hi, resolution)
        und.append(boxes[rest & (dim < 0)])
        go = rest & (dim >= 0)
        if stop_when_feasible and ok.any():
            und.append(boxes[go])
            break
        if not go.any():
            break
        lo, hi = _split(lo[go], hi[go], dim[go], _PARTS[d])
    admissible = np.concatenate(adm) if adm else np.zeros((0, d, 2))
    if d == 1:
        admissible = _merge_1d(admissible)
    undecided = np.concatenate(und) if und else np.zeros((0, d, 2))
    return DeltaSet(
        per_freedom=per_freedom,
        bounds=bounds,
        admissible=admissible,
        inadmissible=np.concatenate(inadm) if inadm else np.zeros((0, d, 2)),
        excluded_by=tuple(why),
        undecided=undecided,
        boxes=evaluated,
        time_s=time.perf_counter() - t0,
    )


@dataclass(frozen=True)
class SignProof:
    """The sign argument at one pose: a ratio negative for every Delta of a set.

    Attributes
    ----------
    measure : str
        ``"det_hex_ratio"`` or ``"det_tri_ratio"``.
    negative : bool
        Proven: the ratio is < 0 for every Delta of ``bounds``.
    positive_at : np.ndarray or None, shape (d,)
        A Delta where the ratio is proven > 0 (then ``negative`` is False).
    max_upper_bound : float
        The largest proven upper bound of the ratio over the boxes (< 0 when negative).
    bounds : np.ndarray, shape (d, 2)
    per_freedom : bool
    boxes : int
    time_s : float
    """

    measure: str
    negative: bool
    positive_at: np.ndarray | None
    max_upper_bound: float
    bounds: np.ndarray
    per_freedom: bool
    boxes: int
    time_s: float
    undecided: np.ndarray = field(default_factory=lambda: np.zeros((0, 1, 2)))

    @property
    def sign(self) -> int:
        """-1 proven negative everywhere, +1 proven positive somewhere, 0 undecided."""
        if self.negative:
            return -1
        return 1 if self.positive_at is not None else 0

    def reason(self) -> str:
        """``det_hex_ratio < 0 for every scalar Delta in [0, 1] (proven; max ...)``."""
        scope = _scope(self.bounds, self.per_freedom)
        if self.negative:
            return (
                f"{self.measure} < 0 for every {scope} (proven; at most {self.max_upper_bound:.4g})"
            )
        if self.positive_at is not None:
            return f"{self.measure} > 0 at Delta = {np.round(self.positive_at, 6).tolist()}"
        return f"the sign of {self.measure} over every {scope} is undecided"


def prove_ratio_negative(
    robot,
    pose,
    measure: str = "det_hex_ratio",
    *,
    delta_bounds=(0.0, 1.0),
    per_freedom: bool = False,
    resolution: float | None = None,
    max_boxes: int | None = None,
) -> SignProof:
    """Prove ``measure < 0`` for every Delta of ``delta_bounds`` at ``pose``, or find a Delta
    where it is proven > 0.

    Parameters
    ----------
    robot : Robot-like
    pose : array_like, shape (6,)
    measure : str
        ``"det_hex_ratio"`` or ``"det_tri_ratio"``.
    delta_bounds, per_freedom, resolution, max_boxes
        As for :func:`delta_admissible_set`.

    Returns
    -------
    SignProof
    """
    if measure not in ("det_hex_ratio", "det_tri_ratio"):
        raise InputError("measure must be det_hex_ratio or det_tri_ratio")
    t0 = time.perf_counter()
    check_float_environment()
    bounds = _delta_bounds(delta_bounds, per_freedom)
    d = bounds.shape[0]
    resolution = _resolution(bounds, resolution)
    max_boxes = _budget(bounds, max_boxes)
    limits = _Limits.make(-1e300, 1e300, 0.0, 0.0)  # only the ratio rows matter here
    row = _HEX if measure == "det_hex_ratio" else _TRI
    pose_pts = _pose_points(pose)
    lo, hi = bounds[None, :, 0].copy(), bounds[None, :, 1].copy()
    evaluated = 0
    worst = -np.inf
    und = []
    positive_at = None
    while len(lo):
        if evaluated + len(lo) > max_boxes:
            und.append(np.stack([lo, hi], axis=-1))
            break
        evaluated += len(lo)
        batch = _evaluate_deltas(robot, pose_pts, lo, hi, limits)
        r, r_mid = (batch.rh, batch.rh_mid) if row == _HEX else (batch.rt, batch.rt_mid)
        neg = r.hi < 0.0
        if np.any(neg):
            worst = max(worst, float(np.max(r.hi[neg])))
        pos = np.flatnonzero(r_mid.lo > 0.0)
        if len(pos):
            positive_at = batch.mid[pos[0]].copy()
            break
        rest = ~neg
        rows = np.zeros((batch.smear.shape[0], len(lo)), dtype=bool)
        rows[row] = True
        dim = _split_dim(batch, rows, lo, hi, resolution)
        und.append(np.stack([lo, hi], axis=-1)[rest & (dim < 0)])
        go = rest & (dim >= 0)
        if not go.any():
            break
        lo, hi = _split(lo[go], hi[go], dim[go], _PARTS[d])
    undecided = np.concatenate(und) if und else np.zeros((0, d, 2))
    negative = positive_at is None and len(undecided) == 0
    return SignProof(
        measure=measure,
        negative=negative,
        positive_at=positive_at,
        max_upper_bound=worst if negative else float("nan"),
        bounds=bounds,
        per_freedom=per_freedom,
        boxes=evaluated,
        time_s=time.perf_counter() - t0,
        undecided=undecided,
    )
