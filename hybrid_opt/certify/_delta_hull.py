"""Delta within ``delta_bounds`` proven by the convex hull of control points.

A spline lies within the convex hull of its control points, piece by piece. Two forms:

- a B-spline with known control points (:attr:`~hybrid_opt.paths.PPolyPiece.control`: the
  optimal planners' ``B(u) @ c_delta``): on the closed knot span ``[t_s, t_{s+1}]`` the
  spline is ``sum_j N_j(u) c_j`` over ``j = s - k .. s`` (k the degree) with ``N_j >= 0``
  and ``sum_j N_j = 1`` exactly, so ``min_j c_j <= Delta(u) <= max_j c_j``. The control
  points are floats compared directly with the bounds: the bound adds no over-estimation
  and no rounding at all.
- any piecewise polynomial (:class:`~hybrid_opt.paths.PPolyPiece`: the greedy path's C2
  spline through its samples, whose float coefficients need not join exactly, or a
  B-spline with a control point outside the bounds): the polynomial of a piece restricted
  to ``[a, b]`` is written in Bernstein form on ``[a, b]`` (a Bezier curve, the one-span
  B-spline of its coefficients) and bounded by the hull of those coefficients, computed in
  interval arithmetic with outward rounding; the interval is halved where that is not yet
  enough (the hull converges to the range as the square of the width, where interval
  Horner evaluation converges linearly).

Soundness. The function proven is the one the interval proof encloses (the exact-arithmetic
spline of the float control points, or the piecewise polynomial of the float or interval
coefficients). In the B-spline form nothing is computed but comparisons of floats. In the
Bernstein form every operation (the shift to ``a``, the powers of the width, the binomial
ratios) is outward-rounded interval arithmetic on intervals containing the exact operands,
so each computed coefficient interval contains the exact Bernstein coefficient, and the
exact polynomial lies within their hull on ``[a, b]``. The bounds are checked with the
project's slack :data:`~hybrid_opt.kinematics.DELTA_SLACK` (1e-9), as the dense check and
the interval proof check them: it covers the planner's floating-point evaluation of the same
convex combination (at most a few ulps of ``max |c_j|`` away from the exact value).
"""

from __future__ import annotations

from math import comb

import numpy as np

from hybrid_opt.kinematics import DELTA_SLACK, Interval
from hybrid_opt.paths import PPolyPiece

__all__ = ["BISECTIONS", "bernstein_range", "control_point_range", "hull_within"]

#: halvings at most of an interval whose Bernstein hull is not yet within the bounds
BISECTIONS = 16
#: live sub-intervals at most in one halving round (beyond it the rest stay unproven)
MAX_PARTS = 4096


def control_point_range(piece, a, b) -> tuple[np.ndarray, np.ndarray] | None:
    """``[min, max]`` of the control points acting on each ``[a_i, b_i]``, each shape (M, k);
    None when the piece has no known control points.

    Parameters
    ----------
    piece : Piece
        A Delta piece; only a :class:`~hybrid_opt.paths.PPolyPiece` built from a B-spline
        carries its control points.
    a, b : array_like, shape (M,)
        ``0 <= a <= b <= 1``.
    """
    control = getattr(piece, "control", None)
    if control is None:
        return None
    first, last = control.active(a, b)
    pts = control.points
    idx = np.arange(pts.shape[0])
    mask = (idx[None, :] >= first[:, None]) & (idx[None, :] <= last[:, None])  # (M, n)
    big = np.where(mask[:, :, None], pts[None, :, :], np.inf)
    small = np.where(mask[:, :, None], pts[None, :, :], -np.inf)
    return big.min(axis=1), small.max(axis=1)


def bernstein_range(piece: PPolyPiece, a, b) -> Interval:
    """An enclosure of a piecewise polynomial over each ``[a_i, b_i]`` by the hull of its
    Bernstein coefficients on the part of each polynomial piece that ``[a_i, b_i]`` meets,
    shape (M, k).

    Parameters
    ----------
    piece : PPolyPiece
        Coefficients ``c[m, p]`` of ``(u - x_p)^(K - m)``, intervals.
    a, b : array_like, shape (M,)
        Within the piece's domain, ``a <= b``.
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    x = piece.breaks
    n = len(x) - 1
    ia = np.clip(np.searchsorted(x, a, side="right") - 1, 0, n - 1)
    ib = np.maximum(np.clip(np.searchsorted(x, b, side="left") - 1, 0, n - 1), ia)
    lo = hi = None
    for s in range(int(np.max(ib - ia, initial=0)) + 1):
        p = np.minimum(ia + s, ib)
        lo_u = np.maximum(a, x[p])
        hi_u = np.maximum(np.minimum(b, x[p + 1]), lo_u)
        part = _bernstein_hull(piece.coeffs[:, p, :], x[p], lo_u, hi_u)
        lo = part.lo if lo is None else np.minimum(lo, part.lo)
        hi = part.hi if hi is None else np.maximum(hi, part.hi)
    return Interval(lo, hi)


def _bernstein_hull(c: Interval, x_p, lo_u, hi_u) -> Interval:
    """The hull of the Bernstein coefficients on ``[lo_u, hi_u]`` (each shape (M,)) of the
    polynomials ``sum_m c[m] y^(K - m)`` in ``y = u - x_p``; ``c`` shape (K + 1, M, k)."""
    # y_a = lo_u - x_p and the width hi_u - lo_u, as intervals containing the exact values
    # (both >= 0 exactly: the rounded lower ends may not go below 0)
    ya = Interval.point(lo_u) - Interval.point(x_p)
    ya = Interval(np.maximum(ya.lo, 0.0), ya.hi).expand()
    w = Interval.point(hi_u) - Interval.point(lo_u)
    w = Interval(np.maximum(w.lo, 0.0), w.hi).expand()
    order = c.lo.shape[0]  # K + 1
    deg = order - 1
    # ascending coefficients; Taylor shift to y_a by repeated synthetic division
    t = [c[deg - j] for j in range(order)]
    for i in range(deg):
        for j in range(deg - 1, i - 1, -1):
            t[j] = t[j] + ya * t[j + 1]
    # scale to t in [0, 1]: e_j = t_j w^j
    e, wj = [t[0]], None
    for j in range(1, order):
        wj = w if wj is None else wj * w
        e.append(t[j] * wj)
    lo = hi = None
    for i in range(order):  # b_i = sum_{j <= i} C(i, j) / C(K, j) e_j
        total = e[0]
        for j in range(1, i + 1):
            total = total + e[j] * float(comb(i, j)) / float(comb(deg, j))
        lo = total.lo if lo is None else np.minimum(lo, total.lo)
        hi = total.hi if hi is None else np.maximum(hi, total.hi)
    return Interval(lo, hi)


def hull_within(piece, a, b, bounds: tuple[float, float]) -> np.ndarray:
    """Whether Delta is proven within ``bounds`` (with :data:`DELTA_SLACK`) on each
    ``[a_i, b_i]`` by a convex hull: of the B-spline's control points where the piece has
    them, else (or where those leave the bounds) of Bernstein coefficients, halving an
    interval up to :data:`BISECTIONS` times.

    Parameters
    ----------
    piece : Piece
        Delta (1 or 3 columns).
    a, b : array_like, shape (M,)
        ``0 <= a <= b <= 1``.
    bounds : (float, float)
        ``delta_bounds`` (lo, hi).

    Returns
    -------
    np.ndarray of bool, shape (M,)
        True where proven; False where neither hull proves it (not a proof of a breach).
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    lo, hi = bounds[0] - DELTA_SLACK, bounds[1] + DELTA_SLACK
    ok = np.zeros(len(a), dtype=bool)
    ctrl = control_point_range(piece, a, b)
    if ctrl is not None:
        ok = np.all(ctrl[0] >= lo, axis=1) & np.all(ctrl[1] <= hi, axis=1)
    if ok.all() or not isinstance(piece, PPolyPiece):
        return ok
    # Bernstein hull with halving, on the intervals still open: owner[i] is the interval
    # that part [pa[i], pb[i]] belongs to; an interval is proven when all its parts are
    failed = np.zeros(len(a), dtype=bool)
    owner = np.flatnonzero(~ok)
    pa, pb = a[owner], b[owner]
    for level in range(BISECTIONS + 1):
        val = bernstein_range(piece, pa, pb)
        still = ~(np.all(val.lo >= lo, axis=1) & np.all(val.hi <= hi, axis=1))
        owner, pa, pb = owner[still], pa[still], pb[still]
        if not len(owner):
            break
        if level == BISECTIONS or 2 * len(owner) > MAX_PARTS:
            failed[owner] = True
            break
        mid = 0.5 * (pa + pb)
        # a part whose midpoint lies outside the bounds is a breach: not split further
        at = bernstein_range(piece, mid, mid)
        failed[owner[np.any(at.lo > hi, axis=1) | np.any(at.hi < lo, axis=1)]] = True
        keep = ~failed[owner]
        owner, pa, pb, mid = owner[keep], pa[keep], pb[keep], mid[keep]
        owner = np.concatenate([owner, owner])
        pa, pb = np.concatenate([pa, mid]), np.concatenate([mid, pb])
    return ok | ~failed
