"""The dense check of a constant-acceleration time law against the actuator limits.

On every grid interval of the law (s in [0, 1], time in s) the points of the leg cache are
its rows (:class:`_Rows`); each row's leg speed (mm/s) and acceleration (mm/s^2) is exact
at its s whatever the time it is reached at (:func:`_row_ratios`). :func:`_fill` adds the
points the check needs (a time spacing, a few per interval, and midpoints where the law
curves near a limit, :func:`_curved_gaps`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from hybrid_opt.timing._legs import DENSE_CHUNK

if TYPE_CHECKING:
    from hybrid_opt.timing._legs import _LegCache

__all__ = ["FLAG_RTOL", "INTERVAL_POINTS", "REFINE_PASSES", "REFINE_TOL"]

#: the dense check has at least this many sub-intervals on every grid interval (evenly in s
#: where the law crosses an interval faster than its time spacing gives them: near the ends,
#: where the law is fast, an overshoot between knots can last less than that spacing)
INTERVAL_POINTS = 2
#: passes of the dense check's refinement where the law curves near a limit (_curved_gaps)
REFINE_PASSES = 4
#: ... refining the gaps where the law could exceed a limit by more than this (relative)
REFINE_TOL = 1e-6
#: an interval of the law whose speed or acceleration exceeds the limits by more than this
#: (relative) is corrected (TOPP-RA's own law is at the limits at its knots, up to rounding)
FLAG_RTOL = 1e-10


@dataclass
class _Rows:
    """The dense check's points, by grid interval of the time law.

    Every point of the leg cache (:class:`~hybrid_opt.timing._legs._LegCache`) with s in
    [s_k, s_k+1] is a row of interval k (an interior knot is a row of both its intervals);
    rows are sorted by interval, then by s. ``lam`` is the point's place in its interval,
    (s - s_k) / ds_k; ``idx`` its index in the cache (whose ``dl``, ``ddl`` are not copied:
    memory).
    """

    k: np.ndarray
    s: np.ndarray
    lam: np.ndarray
    idx: np.ndarray
    cache: _LegCache
    starts: np.ndarray | None  # (N + 1,): interval k's rows are starts[k]:starts[k + 1]

    def subset(self, intervals: np.ndarray) -> _Rows:
        """The rows of the intervals where ``intervals`` (bool (N,)) is true (no starts)."""
        sel = intervals[self.k]
        return _Rows(self.k[sel], self.s[sel], self.lam[sel], self.idx[sel], self.cache, None)

    def derivatives(self, sl: slice) -> tuple[np.ndarray, np.ndarray]:
        """dl/ds and d2l/ds2 at rows ``sl``."""
        i = self.idx[sl]
        return self.cache.dl[i], self.cache.ddl[i]

    @classmethod
    def of(cls, cache: _LegCache, grid: np.ndarray) -> _Rows:
        n = len(grid) - 1
        s = cache.s
        k = np.clip(np.searchsorted(grid, s, side="right") - 1, 0, n - 1)
        knot = (s == grid[k]) & (k > 0)  # interior knots: also the end of interval k - 1
        idx = np.concatenate([np.arange(len(s)), np.flatnonzero(knot)])
        kk = np.concatenate([k, k[knot] - 1])
        order = np.lexsort((s[idx], kk))
        idx, kk = idx[order], kk[order]
        ds = np.diff(grid)
        lam = np.clip((s[idx] - grid[kk]) / ds[kk], 0.0, 1.0)
        starts = np.searchsorted(kk, np.arange(n + 1))
        return cls(kk, s[idx], lam, idx, cache, starts)


def _row_ratios(rows: _Rows, b: np.ndarray, ds: np.ndarray, v_max, a_max):
    """|v| / v_max and |a| / a_max of the constant-acceleration law at every row (largest
    over the legs).

    On interval k the law has sdot^2 = b linear in s and a constant sddot, so at a point
    ``v = l'(s) sqrt(b(s))`` and ``a = l''(s) b(s) + l'(s) sddot_k``, with
    ``b(s) = (1 - lam) b_k + lam b_k+1`` and ``sddot_k = (b_k+1 - b_k) / (2 ds_k)``: exact at
    any point of the interval, whatever the time it is reached at; at a knot both
    intervals' accelerations are checked (sddot jumps there).
    """
    acc = 0.5 * (b[1:] - b[:-1]) / ds
    k, lam = rows.k, rows.lam
    bs = np.maximum((1.0 - lam) * b[k] + lam * b[k + 1], 0.0)
    vr, ar = np.empty(len(k)), np.empty(len(k))
    for c in range(0, len(k), DENSE_CHUNK):  # bounds the temporaries' memory
        sl = slice(c, c + DENSE_CHUNK)
        dl, ddl = rows.derivatives(sl)
        vr[sl] = np.max(np.abs(dl) / v_max, axis=1) * np.sqrt(bs[sl])
        a = ddl * bs[sl, None] + dl * acc[k[sl], None]
        ar[sl] = np.max(np.abs(a) / a_max, axis=1)
    return vr, ar


def _interval_ratios(rows: _Rows, b: np.ndarray, ds: np.ndarray, v_max, a_max):
    """Largest |v| / v_max and |a| / a_max of the law on every grid interval, over the
    interval's rows (arrays (N,)); see :func:`_row_ratios`."""
    vr, ar = _row_ratios(rows, b, ds, v_max, a_max)
    first = rows.starts[:-1]
    return np.maximum.reduceat(vr, first), np.maximum.reduceat(ar, first)


def _local_times(rows: _Rows, grid: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Time of every row since the start of its interval, under the law b."""
    k = rows.k
    sd = np.sqrt(b)
    bs = np.maximum((1.0 - rows.lam) * b[k] + rows.lam * b[k + 1], 0.0)
    den = sd[k] + np.sqrt(bs)
    ds_in = rows.s - grid[k]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(ds_in > 0, 2.0 * ds_in / den, 0.0)
    return t


def _fill(
    cache: _LegCache, grid: np.ndarray, b: np.ndarray, h: float, v_max, a_max, changed=None
) -> _Rows:
    """Add the dense check's points of the law b to the cache (those it does not have yet)
    and return its rows then.

    The dense check: every knot (with both its intervals' accelerations); on every grid
    interval, points so that no two consecutive ones are more than h apart in the law's
    time, and at least :data:`INTERVAL_POINTS` sub-intervals in s; then midpoints where the
    law, near a limit, curves enough to cross it between two points (:func:`_curved_gaps`,
    at most :data:`REFINE_PASSES` times). Only on the intervals ``changed`` (bool (N,)),
    when given: the law of the others is the one their points were added for.
    """
    n = len(grid) - 1
    todo = np.ones(n, dtype=bool) if changed is None else np.asarray(changed, dtype=bool)
    ds = np.diff(grid)
    sd = np.sqrt(b)
    acc = 0.5 * (b[1:] - b[:-1]) / ds
    rows = _Rows.of(cache, grid)
    few = np.flatnonzero(todo & (np.diff(rows.starts) < INTERVAL_POINTS + 1))
    if len(few):  # fast intervals: a few points evenly in s as well
        lam = np.arange(1, INTERVAL_POINTS) / INTERVAL_POINTS
        cache.add((grid[few][:, None] + ds[few][:, None] * lam[None, :]).ravel())
        rows = _Rows.of(cache, grid)
    sub = rows.subset(todo)
    t = _local_times(sub, grid, b)
    gap = np.diff(t)
    same = sub.k[1:] == sub.k[:-1]
    wide = np.flatnonzero(same & (gap > h))
    if len(wide):
        extra = np.maximum(np.ceil(gap[wide] / h).astype(int) - 1, 1)  # points per gap
        at = np.repeat(wide, extra)
        j = np.arange(len(at)) - np.repeat(np.cumsum(extra) - extra, extra) + 1
        tt = t[at] + gap[at] * j / np.repeat(extra + 1, extra)
        k = sub.k[at]
        s = grid[k] + sd[k] * tt + 0.5 * acc[k] * tt**2
        cache.add(np.clip(s, sub.s[at], sub.s[at + 1]))
        rows = _Rows.of(cache, grid)
    for _ in range(REFINE_PASSES):
        mid = _curved_gaps(rows.subset(todo), b, ds, v_max, a_max)
        if not len(mid):
            break
        cache.add(mid)
        rows = _Rows.of(cache, grid)
        todo = np.zeros(n, dtype=bool)
        todo[np.clip(np.searchsorted(grid, mid, side="right") - 1, 0, n - 1)] = True
    return rows


def _curved_gaps(rows: _Rows, b, ds, v_max, a_max) -> np.ndarray:
    """Midpoints of the gaps between consecutive rows of an interval where the law, near a
    limit, curves enough that it could cross the limit between them.

    Between two rows the largest ratio (|v| / v_max, |a| / a_max) is estimated as the
    larger of theirs plus ``c h^2 / 8``, c the largest concavity (minus the second divided
    difference) of the ratio at either end and h the gap in s (a fast law on a curved
    stretch: 4e-4 of the limit between points of the dense check 0.25 ms apart, seen on a
    task segment). Gaps shorter than 1/256 of their interval (the instants next to the
    knots) are left out of the estimate (rounding), and excesses estimated below
    :data:`REFINE_TOL`.
    """
    vr, ar = _row_ratios(rows, b, ds, v_max, a_max)
    r = np.maximum(vr, ar)
    h = np.diff(rows.s)
    same = (rows.k[1:] == rows.k[:-1]) & (h > ds[rows.k[:-1]] / 256)
    slope = np.where(same, np.diff(r) / np.where(same, h, 1.0), np.nan)
    # second divided difference at row i (gaps i - 1 and i both usable)
    both = same[:-1] & same[1:]
    curv = np.zeros(len(r))
    with np.errstate(invalid="ignore"):
        c = -np.diff(slope) * 2.0 / (h[:-1] + h[1:])  # concave: > 0 (convex ones peak at rows)
    curv[1:-1] = np.where(both, np.maximum(c, 0.0), 0.0)
    gap_curv = np.maximum(curv[:-1], curv[1:])
    est = np.maximum(r[:-1], r[1:]) + gap_curv * h**2 / 8.0
    wide = np.flatnonzero(same & (est > 1.0 + FLAG_RTOL) & (gap_curv * h**2 / 8.0 > REFINE_TOL))
    return 0.5 * (rows.s[wide] + rows.s[wide + 1])
