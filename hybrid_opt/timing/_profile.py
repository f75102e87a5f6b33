"""Time-optimal actuator profiles of certified paths, with TOPP-RA.

The nine-actuator path ``l(s)``, s = u in [0, 1], is evaluated with exact derivatives
through the model (:meth:`Robot.leg_derivatives`); TOPP-RA (:mod:`hybrid_opt.timing._topp`) finds
the fastest rest-to-rest time law under per-actuator speed and acceleration limits, and the
law of toppra's ``ParametrizeConstAccel`` (constant d2s/dt2 between grid points) is the
time law.
Before anything is written, the profile is verified: speeds and accelerations within the
limits (tolerance :data:`LIMIT_RTOL`) at every control period and on a dense check of the
law, at least 20 points per control period of the law's time plus every knot (with both
its intervals' accelerations, see :func:`_fill`), legs on the certified path, and a replay
through forward kinematics.

Between TOPP-RA's grid points the law can overshoot the limits (TOPP-RA constrains it at
the grid points only). Where the dense check finds it over a limit, the law is corrected
locally (:func:`_verified_law`): sdot is lowered at the knots of the offending intervals,
their neighbours are repaired where that puts them over a limit, and everything is checked
again; a uniform time stretch of TOPP-RA's law, as before issue 9, is the fallback if that
does not converge (``Profile.time_correction`` says which). The derivatives of the legs are
evaluated once per point of the path (:class:`_LegCache`), shared by TOPP-RA's grid, the
dense check and the control periods. toppra itself (which imports matplotlib.pyplot and
scipy.interpolate) is not used to time a path; :func:`hybrid_opt.testing.toppra_reference`
runs it on the same path, to check against.

Which path of a planner's result is timed (the greedy path is timed as its spline) is the
pipeline's business (:mod:`hybrid_opt.runs._pipeline`), not this module's.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from hybrid_opt.errors import InputError, KinematicsError, TimingError
from hybrid_opt.kinematics import forward_kinematics
from hybrid_opt.paths import PlannedPath

if TYPE_CHECKING:
    from hybrid_opt.kinematics import Robot
    from hybrid_opt.problem import Problem

__all__ = ["Profile", "path_bounds", "replay", "time_optimal_profile"]

#: TOPP-RA grid points along s: at least this many, and 8 per planning interval, so that the
#: grid resolves the path's features (a coarser grid leaves overshoots between grid points
#: that the correction of the law must absorb, and TOPP-RA's own law is further from the optimum)
GRID_POINTS = 201
GRID_PER_INTERVAL = 8
#: relative tolerance of the speed and acceleration checks
LIMIT_RTOL = 1e-9
#: a uniform time stretch (the fallback of the local correction; the jerk stage's) is made
#: this much larger than the dense check asks for, so that the control samples, which fall
#: between the check's points, honour the limits too
STRETCH_SAFETY = 1e-6
#: the dense check: no two of its points of a grid interval further apart in the law's time
#: than the control period over this
DENSE_PER_PERIOD = 20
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
#: rounds of the local correction of the law, then of the uniform stretch it falls back on
LOCAL_ROUNDS = 12
UNIFORM_ROUNDS = 5
#: the local correction slows an interval over a limit to this much below the limits, relative
#: (speed; acceleration twice that), so that the points between the dense check's honour the
#: limits too (on the greedy spline, a point 8e-6 in s from one of the check's was 2e-5 over
#: the limit the check held); it costs at most this much of the duration, where applied
LOCAL_MARGIN = 1e-4
#: the local correction's repair of a neighbour lowers sdot^2 at one knot by at most this
#: factor; a repair that would need more slows the whole interval instead (a steep step of
#: sdot^2 at one knot is a large acceleration of the next interval)
MIN_KNOT_FACTOR = 0.5
#: cap on ds/dt, as a multiple of the mean rate 1 / duration_lower_bound_s (see
#: hybrid_opt.timing._topp and testing.toppra_path)
S_RATE_CAP = 50.0
#: the caps tried in turn when TOPP-RA calls a path uncontrollable (see time_optimal_profile)
S_RATE_CAPS = (S_RATE_CAP, 20.0, 200.0, 10.0)
#: the longest profile written, in control periods (e.g. 500 s at 100 Hz): the verification
#: evaluates 20 points per period, and a longer profile takes minutes on this machine; a
#: profile estimated longer is refused before TOPP-RA runs (a unit mistake in v_max, often)
MAX_ROWS = 50_000
#: points evaluated at once by the dense check (bounds its memory to ~100 MB)
DENSE_CHUNK = 100_000
#: the replay must reproduce the path's pose within these (mm, rad)
REPLAY_TOL = (1e-6, 1e-8)


class _LegCache:
    """``l``, ``dl/ds`` and ``d2l/ds2`` of a path's legs, each point evaluated once.

    Calling it with path parameters s returns the three arrays (M, 9) at s, evaluating the
    model (:meth:`Robot.leg_derivatives`) only at the values of s it has not seen (exact
    float equality). Its points, sorted, are also the points of the dense check (any point
    of an interval of the time law is a valid check point of that interval's law, see
    :func:`_interval_ratios`).
    """

    def __init__(self, robot: Robot, path: PlannedPath):
        self.robot = robot
        self.path = path
        self.s = np.empty(0)
        self.l = np.empty((0, 9))
        self.dl = np.empty((0, 9))
        self.ddl = np.empty((0, 9))
        #: points evaluated (each once)
        self.evaluated = 0

    def __call__(self, s) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s = np.asarray(s, dtype=float).ravel()
        self.add(s)
        idx = np.searchsorted(self.s, s)
        return self.l[idx], self.dl[idx], self.ddl[idx]

    def add(self, s: np.ndarray) -> None:
        """Evaluate the model at the values of s not seen yet."""
        if len(self.s):
            idx = np.minimum(np.searchsorted(self.s, s), len(self.s) - 1)
            s = s[self.s[idx] != s]
        new = np.unique(s)
        if not len(new):
            return
        m = len(self.s) + len(new)
        at = np.searchsorted(self.s, new) + np.arange(len(new))  # the new points' places
        keep = np.ones(m, dtype=bool)
        keep[at] = False
        merged = []
        for old in (self.l, self.dl, self.ddl):
            arr = np.empty((m, 9))
            arr[keep] = old
            merged.append(arr)
        for c in range(0, len(new), DENSE_CHUNK):  # evaluated in chunks (memory)
            part = self.robot.leg_derivatives(*self.path.derivatives(new[c : c + DENSE_CHUNK]))
            for arr, values in zip(merged, part, strict=True):
                arr[at[c : c + DENSE_CHUNK]] = values
        s_all = np.empty(m)
        s_all[keep] = self.s
        s_all[at] = new
        self.s = s_all
        self.l, self.dl, self.ddl = merged
        self.evaluated += len(new)


@dataclass(frozen=True)
class Profile:
    """A verified time-optimal actuator profile.

    Attributes
    ----------
    t : np.ndarray, shape (K,)
        Times, s (one per control period, and the final instant).
    u : np.ndarray, shape (K,)
        Path parameter at those times.
    legs, speeds, accels : np.ndarray, shape (K, 9)
        mm, mm/s, mm/s^2 (exact time derivatives of the legs).
    duration_s : float
    duration_naive_s : float
        Shortest duration of the paper's time law u = t / T meeting both limits.
    duration_lower_bound_s : float
        The speed-limit bound: integral of max_i |dl_i/du| / v_max_i.
    time_stretch : float
        The profile's duration over TOPP-RA's (``duration_toppra_s``): what the correction
        of the constant-acceleration law (local, or the uniform stretch it falls back on,
        see ``time_correction``) cost; 1.0 when none was needed. For a jerk-limited
        profile, the jerk stage's own uniform stretch (:mod:`hybrid_opt.timing._jerk`).
    max_speed_ratio, max_accel_ratio : float
        Largest |v| / v_max and |a| / a_max found (control periods and the dense grid).
    max_leg_error : float
        Largest distance of a profile leg from the certified path's leg at the same u, mm.
    replay_position_error, replay_angle_error : float
        Largest end-effector error of the forward-kinematics replay, mm and rad.
    toppra_time_s : float
    jerks : np.ndarray, shape (K, 9), or None
        mm/s^3, when a jerk limit is set (the jerk stage, :mod:`hybrid_opt.timing._jerk`).
    duration_jerk_free_s : float or None
        TOPP-RA's duration without the jerk limit (s), when one is set.
    max_jerk_ratio : float or None
        Largest |j| / j_max found (control periods and the dense grid).
    jerk_time_s : float or None
        Time of the jerk stage (NLP build, solve and verification), s.
    jerk_info : dict or None
        The jerk NLP's IPOPT status, iterations, build and solve times and grid intervals.
    duration_toppra_s : float or None
        TOPP-RA's duration, before the correction of its law.
    time_correction : str
        How TOPP-RA's law was made to honour the limits between its grid points: ``"none"``
        (it did), ``"local"`` (sdot lowered around the grid intervals over a limit only)
        or ``"uniform"`` (the local correction did not converge: the whole law stretched).
    corrected_intervals : int
        Grid intervals of TOPP-RA's law whose sdot changed at either knot.
    correction_rounds : int
        Rounds of the correction loop (each one a check of the whole law).
    evaluated_points : int
        Points of the path at which the legs' derivatives were evaluated, each once: the
        reference durations' sampling, TOPP-RA's grid, the dense check and the control
        periods.
    """

    t: np.ndarray
    u: np.ndarray
    legs: np.ndarray
    speeds: np.ndarray
    accels: np.ndarray
    duration_s: float
    duration_naive_s: float
    duration_lower_bound_s: float
    time_stretch: float
    max_speed_ratio: float
    max_accel_ratio: float
    max_leg_error: float
    replay_position_error: float
    replay_angle_error: float
    toppra_time_s: float
    jerks: np.ndarray | None = None
    duration_jerk_free_s: float | None = None
    max_jerk_ratio: float | None = None
    jerk_time_s: float | None = None
    jerk_info: dict | None = None
    duration_toppra_s: float | None = None
    time_correction: str = "none"
    corrected_intervals: int = 0
    correction_rounds: int = 0
    evaluated_points: int = 0

    def table(self) -> np.ndarray:
        """The rows of ``<method>_profile.csv``: t, u, l1..l9, v1..v9, a1..a9 (and j1..j9
        when the profile has jerks)."""
        cols = [self.t, self.u, self.legs, self.speeds, self.accels]
        return np.column_stack(cols if self.jerks is None else [*cols, self.jerks])

    def summary(self) -> dict:
        return {
            "duration_s": self.duration_s,
            "duration_naive_s": self.duration_naive_s,
            "duration_lower_bound_s": self.duration_lower_bound_s,
            "time_stretch": self.time_stretch,
            "max_speed_ratio": self.max_speed_ratio,
            "max_accel_ratio": self.max_accel_ratio,
            "max_leg_error_mm": self.max_leg_error,
            "replay_position_error_mm": self.replay_position_error,
            "replay_angle_error_rad": self.replay_angle_error,
            "profile_rows": len(self.t),
            "toppra_time_s": self.toppra_time_s,
            "duration_toppra_s": self.duration_toppra_s,
            "time_correction": self.time_correction,
            "corrected_intervals": self.corrected_intervals,
            "correction_rounds": self.correction_rounds,
            **(
                {}
                if self.jerks is None
                else {
                    "duration_jerk_free_s": self.duration_jerk_free_s,
                    "max_jerk_ratio": self.max_jerk_ratio,
                    "jerk_time_s": self.jerk_time_s,
                    "jerk": self.jerk_info,
                }
            ),
        }


def path_bounds(
    robot: Robot, path: PlannedPath, v_max, a_max, n: int = 2001
) -> tuple[float, float]:
    """The naive duration (u = t / T) and the speed-limit lower bound, s."""
    u = np.linspace(0.0, 1.0, n)
    _, dl, ddl = robot.leg_derivatives(*path.derivatives(u))
    return _bounds(u, dl, ddl, v_max, a_max)


def _bounds(u, dl, ddl, v_max, a_max) -> tuple[float, float]:
    naive = max(float(np.max(np.abs(dl) / v_max)), float(np.sqrt(np.max(np.abs(ddl) / a_max))))
    rate = np.max(np.abs(dl) / v_max, axis=1)
    lower = float(np.sum(0.5 * (rate[1:] + rate[:-1]) * np.diff(u)))
    return naive, lower


def _time_law(grid: np.ndarray, sd: np.ndarray):
    """The constant-acceleration law of ParametrizeConstAccel: knot times and accelerations."""
    ds = np.diff(grid)
    dt = 2 * ds / (sd[:-1] + sd[1:])
    ts = np.concatenate([[0.0], np.cumsum(dt)])
    acc = 0.5 * (sd[1:] ** 2 - sd[:-1] ** 2) / ds
    return ts, acc


def _eval_law(grid, sd, ts, acc, t):
    """s, ds/dt, d2s/dt2 at times t (within [0, ts[-1]])."""
    k = np.clip(np.searchsorted(ts, t, side="right") - 1, 0, len(acc) - 1)
    dt = t - ts[k]
    s = grid[k] + sd[k] * dt + 0.5 * acc[k] * dt**2
    v = sd[k] + acc[k] * dt
    return np.clip(s, 0.0, 1.0), np.maximum(v, 0.0), acc[k]


@dataclass
class _Rows:
    """The dense check's points, by grid interval of the time law.

    Every point of the leg cache (:class:`_LegCache`) with s in [s_k, s_k+1] is a row of
    interval k (an interior knot is a row of both its intervals); rows are sorted by
    interval, then by s. ``lam`` is the point's place in its interval, (s - s_k) / ds_k;
    ``idx`` its index in the cache (whose ``dl``, ``ddl`` are not copied: memory).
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


def _least(num: np.ndarray, den: np.ndarray) -> float:
    """The largest x with ``den x <= num`` on every row where den > 0 (inf if none)."""
    pos = den > 0
    if not np.any(pos):
        return np.inf
    return float(np.min(num[pos] / den[pos]))


def _correct_locally(b, bad, rv, ra, rows, grid, v_max, a_max):
    """One round of the local correction of the law b = sdot^2 at the grid's knots.

    Every interval over a limit is slowed as a whole (b at both its knots times one factor,
    which divides its speeds by sqrt of it and its accelerations by it, exactly) to
    ``1 - LOCAL_MARGIN`` of its limits; then the neighbours whose knot was lowered are
    repaired where the change put them over a limit (lowering b at a knot raises the
    acceleration of the interval after it and steepens the deceleration of the interval
    before it): backwards, the knot before is lowered to the most its interval allows, and
    forwards the knot after, until an interval is within its limits as it is (a repair
    that one knot could only make by more than :data:`MIN_KNOT_FACTOR` slows the interval
    as a whole instead). Only lowers b; the caller checks everything again.

    On interval j every row is linear in (b_j, b_j+1): ``(v / v_max)^2 = W0 b_j + W1 b_j+1``
    and ``a / a_max = P b_j + Q b_j+1`` (per leg), so the most a knot may keep given the
    other is a minimum of ratios.
    """
    n = len(b) - 1
    ds = np.diff(grid)
    margin = (1.0 - LOCAL_MARGIN) ** 2
    # an interval is slowed to its own overshoot below the limits, LOCAL_MARGIN at most:
    # an overshoot smaller than the margin costs no more than a uniform stretch would
    need = np.maximum(rv[bad], np.sqrt(ra[bad]))
    own = (1.0 - np.clip(need - 1.0, STRETCH_SAFETY, LOCAL_MARGIN)) ** 2
    c = np.ones(n)
    c[bad] = np.minimum(1.0, own / need**2)
    f = np.ones(n + 1)
    f[:-1] = np.minimum(f[:-1], c)
    f[1:] = np.minimum(f[1:], c)
    new = b * f
    starts = rows.starts
    coeffs: dict[int, tuple] = {}

    def coefficients(j: int):
        # interval j's rows: (v / v_max)^2 = W0 b_j + W1 b_j+1, a / a_max = P b_j + Q b_j+1
        if j not in coeffs:
            sl = slice(starts[j], starts[j + 1])
            dl, ddl = rows.derivatives(sl)
            lam = rows.lam[sl][:, None]
            half = 0.5 / ds[j]
            w = np.max((dl / v_max) ** 2, axis=1)
            coeffs[j] = (
                (ddl * (1.0 - lam) - dl * half) / a_max,
                (ddl * lam + dl * half) / a_max,
                w * (1.0 - lam[:, 0]),
                w * lam[:, 0],
            )
        return coeffs[j]

    def excess(j: int) -> float:
        P, Q, W0, W1 = coefficients(j)
        acc = float(np.max(np.abs(P * new[j] + Q * new[j + 1])))
        speed = float(np.max(W0 * new[j] + W1 * new[j + 1]))
        return max(acc, np.sqrt(max(speed, 0.0))) - 1.0

    def targets(over: float) -> tuple[float, float]:
        # a repair that a real overshoot asks for keeps the safety margin; one of the order
        # of the margin itself (a neighbour's margin, passed on) goes to the limits
        return (margin, margin) if over > LOCAL_MARGIN else (1.0, 1.0)

    def most(j: int, own: int, other: int, over: float) -> float:
        # the largest b at knot ``own`` of interval j, b at knot ``other`` given
        ta, tv = targets(over)
        P, Q, W0, W1 = coefficients(j)
        (po, pt), (wo, wt) = ((P, Q), (W0, W1)) if own == j else ((Q, P), (W1, W0))
        po, rest = po.ravel(), (pt * new[other]).ravel()
        return min(
            _least(ta - rest, po),
            _least(ta + rest, -po),
            _least(tv - wt * new[other], wo),
        )

    def repair(j: int, own: int, other: int, over: float) -> None:
        top = most(j, own, other, over)
        if top >= MIN_KNOT_FACTOR * new[own]:
            new[own] = min(new[own], top)
        else:  # the knot alone cannot mend it (or only by a steep step): slow the interval
            ta, _ = targets(over)
            new[j : j + 2] *= ta / (1.0 + over) ** 2

    for j in range(n - 1, -1, -1):  # backwards: knot j + 1 lowered, interval j over?
        if new[j + 1] < b[j + 1] and not bad[j] and (over := excess(j)) > FLAG_RTOL:
            repair(j, j, j + 1, over)
    for j in range(n):  # forwards: knot j lowered, interval j over?
        if new[j] < b[j] and not bad[j] and (over := excess(j)) > FLAG_RTOL:
            repair(j, j + 1, j, over)
    return new


@dataclass
class _Law:
    """The verified constant-acceleration law and its control-period samples."""

    sd: np.ndarray
    duration: float
    times: np.ndarray
    s: np.ndarray
    legs: np.ndarray
    v: np.ndarray
    a: np.ndarray
    vr: float
    ar: float
    correction: str
    corrected_intervals: int
    rounds: int
    evaluated_points: int


def _verified_law(cache, grid, sd0, v_max, a_max, period) -> _Law:
    """TOPP-RA's law (sdot ``sd0`` at the grid's knots), corrected locally until it honours
    the limits at every point of the dense check and at every control period.

    The dense check is the set of points of the leg cache (any point of the path is a
    check of the interval it is in, :func:`_row_ratios`), filled (:func:`_fill`) so that
    no two consecutive points of a grid interval are more than 1 / (DENSE_PER_PERIOD
    rate) apart in the law's time, and refined where the law curves near a limit; every
    knot is one, with both its intervals' accelerations. Intervals over a limit (by more
    than :data:`FLAG_RTOL`) are slowed, with their neighbours as the slowing requires
    (:func:`_correct_locally`); the law is checked again on the filled points (new ones
    only where the law changed) and at its control periods (evaluated once the dense
    check passes; they join the dense check), at most :data:`LOCAL_ROUNDS` times. If that
    does not converge, TOPP-RA's law is stretched uniformly instead (as before the local
    correction), at most :data:`UNIFORM_ROUNDS` times.
    """
    ds = np.diff(grid)
    b0 = np.asarray(sd0, float) ** 2
    b = b0.copy()
    h = period / DENSE_PER_PERIOD
    correction, rounds = "none", 0
    changed = None  # the intervals whose law changed in the last round (None: all)
    floor = None
    while True:
        rows = _fill(cache, grid, b, h, v_max, a_max, changed)
        rv, ra = _interval_ratios(rows, b, ds, v_max, a_max)
        # TOPP-RA's law stretched uniformly by its overshoot on every point checked so far:
        # the local correction never lowers a knot below it, so it is never slower than
        # that stretch (a review found it 2.3 % slower on one problem, and once driving
        # sdot to 3e-7 with a 20 GB dense check), and the dense check's size stays bounded
        rv0, ra0 = (
            (rv, ra)
            if floor is None
            else _interval_ratios(_Rows.of(cache, grid), b0, ds, v_max, a_max)
        )
        need0 = max(float(np.max(rv0)), float(np.sqrt(np.max(ra0))), 1.0)
        floor = b0 / (need0 * (1.0 + STRETCH_SAFETY)) ** 2
        longest = float(_time_law(grid, np.sqrt(floor))[0][-1])
        if longest > MAX_ROWS * period:
            raise TimingError(
                f"the profile would last {longest:.3g} s after its correction, over "
                f"{MAX_ROWS:,} control periods of {period:g} s"
            )
        bad = np.maximum(rv, ra) > 1.0 + FLAG_RTOL
        if not np.any(bad):
            sd = np.sqrt(b)
            ts, acc = _time_law(grid, sd)
            total = float(ts[-1])
            times = np.arange(0.0, total, period)
            if total - times[-1] > 1e-12:
                times = np.append(times, total)
            s, sdot, sddot = _eval_law(grid, sd, ts, acc, times)
            legs, dl, ddl = cache(s)  # the samples join the dense check
            v = dl * sdot[:, None]
            a = ddl * (sdot**2)[:, None] + dl * sddot[:, None]
            svr = np.max(np.abs(v) / v_max, axis=1)
            sar = np.max(np.abs(a) / a_max, axis=1)
            if max(svr.max(), sar.max()) <= 1.0 + FLAG_RTOL:
                break
            rows = _Rows.of(cache, grid)
            rv, ra = _interval_ratios(rows, b, ds, v_max, a_max)
            # a sample over a limit flags its interval (in time) even if the interval's
            # rows, in s, are not (they agree but for rounding at a knot)
            k = np.clip(np.searchsorted(ts, times, side="right") - 1, 0, len(ds) - 1)
            np.maximum.at(rv, k, svr)
            np.maximum.at(ra, k, sar)
            bad = np.maximum(rv, ra) > 1.0 + FLAG_RTOL
        rounds += 1
        if rounds > LOCAL_ROUNDS + UNIFORM_ROUNDS:
            raise TimingError(
                f"profile breaks the limits (speed {np.max(rv):.6f}, acceleration "
                f"{np.max(ra):.6f} of the limit) after {rounds - 1} rounds of correction"
            )
        before = b
        if rounds <= LOCAL_ROUNDS:
            correction = "local"
            b = np.maximum(_correct_locally(b, bad, rv, ra, rows, grid, v_max, a_max), floor)
            knot = b != before
            changed = knot[:-1] | knot[1:]
            continue
        if correction != "uniform":  # the local loop did not converge: TOPP-RA's law, stretched
            correction = "uniform"
            b = b0.copy()
            rv, ra = _interval_ratios(_Rows.of(cache, grid), b, ds, v_max, a_max)
        need = max(float(np.max(rv)), float(np.sqrt(np.max(ra))))
        b = b / (max(need, 1.0) * (1.0 + STRETCH_SAFETY)) ** 2
        changed = None
    vr = max(float(np.max(rv)), float(svr.max()))
    ar = max(float(np.max(ra)), float(sar.max()))
    changed = b != b0
    corrected = int(np.count_nonzero(changed[:-1] | changed[1:]))
    return _Law(
        sd=np.sqrt(b),
        duration=total,
        times=times,
        s=s,
        legs=legs,
        v=v,
        a=a,
        vr=vr,
        ar=ar,
        correction=correction,
        corrected_intervals=corrected,
        rounds=rounds,
        evaluated_points=cache.evaluated,
    )


def _limits(name: str, value) -> np.ndarray:
    """Actuator limits as an array (9,) of positive finite numbers (mm/s or mm/s^2)."""
    raw = np.asarray(value)
    if raw.dtype.kind not in "iuf":
        raise InputError(f"{name}: must be real numbers, got {raw.dtype}")
    arr = np.broadcast_to(raw.astype(float), (9,)) if raw.size in (1, 9) else None
    if arr is None or raw.ndim > 1:
        raise InputError(f"{name}: must be one number or nine, got shape {raw.shape}")
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise InputError(f"{name}: must be positive and finite, got {arr.tolist()}")
    return np.array(arr)


def default_grid_points(samples: int) -> int:
    """TOPP-RA grid points for a path planned at ``samples`` samples."""
    return max(GRID_POINTS, GRID_PER_INTERVAL * (samples - 1) + 1)


def time_optimal_profile(
    problem: Problem,
    path: PlannedPath,
    grid_points: int | None = None,
    v_max=None,
    a_max=None,
    j_max=None,
) -> Profile:
    """TOPP-RA profile of a certified path, verified before it is returned.

    Parameters
    ----------
    problem : Problem
        Supplies the robot, the limits (``v_max``, ``a_max``, mm/s and mm/s^2) and
        ``rate_hz``.
    path : PlannedPath
        A certified, twice-differentiable path.
    grid_points : int, optional
        TOPP-RA grid points along s in [0, 1] (default :func:`default_grid_points`).
    v_max, a_max, j_max : array_like, optional
        Overrides of the problem's limits (mm/s, mm/s^2, mm/s^3). With a jerk limit (this
        one or ``problem.j_max``), TOPP-RA's verified profile seeds the jerk stage
        (:func:`hybrid_opt.timing._jerk.jerk_limited_profile`), whose profile is returned.

    Raises
    ------
    TimingError
        TOPP-RA failed (its return code is in the message), or the profile failed its
        verification.
    """
    robot = problem.robot
    v_max = _limits("v_max", problem.v_max if v_max is None else v_max)
    a_max = _limits("a_max", problem.a_max if a_max is None else a_max)
    j_max = problem.j_max if j_max is None else j_max
    j_max = None if j_max is None else _limits("j_max", j_max)
    if grid_points is not None and (
        isinstance(grid_points, bool)
        or not isinstance(grid_points, int | np.integer)
        or not 2 <= grid_points <= 100_001
    ):
        raise InputError(f"grid_points: must be an integer in [2, 100001], got {grid_points!r}")
    # one sampling of the path serves the no-motion test and both reference durations
    if path.derivatives is None:
        raise TimingError(f"the {path.method} path is not twice differentiable in u")
    # every evaluation of the legs' derivatives goes through one cache (each point once):
    # this sampling, TOPP-RA's grid, the dense check and the control periods
    cache = _LegCache(robot, path)
    u = np.linspace(0.0, 1.0, 2001)
    legs0, dl0, ddl0 = cache(u)
    if np.max(np.abs(legs0 - legs0[0])) < STILL_MM:
        still = _still_profile(legs0[-1])
        if j_max is None:
            return still
        return replace(still, jerks=np.zeros((1, 9)), duration_jerk_free_s=0.0, max_jerk_ratio=0.0)
    naive, lower = _bounds(u, dl0, ddl0, v_max, a_max)
    rate_hz = problem.timing.rate_hz
    if lower * rate_hz > MAX_ROWS:  # before TOPP-RA and before anything is allocated
        raise TimingError(
            f"the {path.method} profile would have at least {lower * rate_hz:,.0f} rows (it "
            f"lasts at least {lower:.4g} s at the speed limits, at {rate_hz:g} Hz): over the "
            f"limit of {MAX_ROWS:,}; check the units of v_max (mm/s) and a_max (mm/s^2), or "
            "lower timing.rate_hz"
        )
    from hybrid_opt.timing._topp import topp_ra

    t0 = time.perf_counter()
    grid = np.linspace(0.0, 1.0, grid_points or default_grid_points(len(path.u)))
    _, dl, ddl = cache(grid)
    # Where the legs hardly move (near a stop) nothing but the cap bounds ds/dt, and the
    # controllable sets are badly conditioned: a path found uncontrollable at one ds/dt cap
    # is timed at another (toppra, seen on a task segment whose Delta varies by 1e-6: failed
    # at 50 and 10^4, worked at 20 and 200, durations within 0.1 %); the caps are tried in
    # turn, the first one that works kept.
    for cap in S_RATE_CAPS:
        s_cap = cap / max(lower, 1e-9)
        result = topp_ra(grid, dl, ddl, v_max, a_max, s_cap)
        if result.ok:
            break
    else:
        where = grid[result.stage] if result.stage is not None else float("nan")
        raise TimingError(
            f"TOPP-RA could not time the {path.method} path: {result.code.value} (from "
            f"s = {where:.4g}, at every ds/dt cap {', '.join(f'{c:g}' for c in S_RATE_CAPS)}; "
            "check that v_max and a_max are positive and that the path has no kink or stop "
            "that forces an infinite acceleration)"
        )
    toppra_time = time.perf_counter() - t0
    sd = result.sd
    ts, _ = _time_law(grid, sd)
    duration = float(ts[-1])
    if not np.isfinite(duration) or duration <= 0:
        raise TimingError(f"TOPP-RA returned a non-finite duration for the {path.method} path")
    if duration * problem.timing.rate_hz > MAX_ROWS:
        raise TimingError(
            f"the {path.method} profile would last {duration:.3g} s, over {MAX_ROWS:,} control "
            f"periods at {problem.timing.rate_hz:g} Hz: the path or the limits are not sensible"
        )
    try:
        law = _verified_law(cache, grid, sd, v_max, a_max, 1.0 / problem.timing.rate_hz)
    except TimingError as exc:
        raise TimingError(f"the {path.method} {exc}") from None
    if law.vr > 1 + LIMIT_RTOL or law.ar > 1 + LIMIT_RTOL:
        raise TimingError(
            f"the {path.method} profile breaks the limits (speed {law.vr:.6f}, acceleration "
            f"{law.ar:.6f} of the limit)"
        )
    leg_err, pos_err, ang_err = check_on_path(robot, path, law.s, law.legs, 1e-9, "")
    profile = Profile(
        t=law.times,
        u=law.s,
        legs=law.legs,
        speeds=law.v,
        accels=law.a,
        duration_s=law.duration,
        duration_naive_s=naive,
        duration_lower_bound_s=lower,
        time_stretch=law.duration / duration,
        max_speed_ratio=law.vr,
        max_accel_ratio=law.ar,
        max_leg_error=leg_err,
        replay_position_error=pos_err,
        replay_angle_error=ang_err,
        toppra_time_s=toppra_time,
        duration_toppra_s=duration,
        time_correction=law.correction,
        corrected_intervals=law.corrected_intervals,
        correction_rounds=law.rounds,
        evaluated_points=law.evaluated_points,
    )
    if j_max is None:
        return profile
    from hybrid_opt.timing._jerk import jerk_limited_profile

    return jerk_limited_profile(problem, path, profile, grid, law.sd, v_max, a_max, j_max, s_cap)


#: a path whose legs move less than this (mm, far below an actuator's resolution) is no
#: motion at all: nothing to time (TOPP-RA's solver fails on such paths)
STILL_MM = 1e-3


def _still_profile(end_legs: np.ndarray) -> Profile:
    """The profile of a path along which no leg moves (start = goal): one row at rest."""
    zeros = np.zeros((1, 9))
    return Profile(
        t=np.zeros(1),
        u=np.ones(1),
        legs=end_legs[None, :],
        speeds=zeros,
        accels=zeros,
        duration_s=0.0,
        duration_naive_s=0.0,
        duration_lower_bound_s=0.0,
        time_stretch=1.0,
        max_speed_ratio=0.0,
        max_accel_ratio=0.0,
        max_leg_error=0.0,
        replay_position_error=0.0,
        replay_angle_error=0.0,
        toppra_time_s=0.0,
    )


def check_on_path(
    robot: Robot, path: PlannedPath, s: np.ndarray, legs: np.ndarray, leg_tol: float, what: str
) -> tuple[float, float, float]:
    """A profile's legs (K, 9) at path parameters s (K,) on the certified path (within
    ``leg_tol`` mm) and a replay through forward kinematics (within :data:`REPLAY_TOL`);
    returns the three largest errors (mm, mm, rad).

    Raises
    ------
    TimingError
        The ``what`` profile (e.g. ``"jerk-limited "``) leaves its path.
    """
    poses, deltas = path.curve(s)
    leg_err = float(np.max(np.abs(robot.leg_lengths(poses, deltas) - legs)))
    pos_err, ang_err = replay(robot, legs, poses, deltas)
    if leg_err > leg_tol or pos_err > REPLAY_TOL[0] or ang_err > REPLAY_TOL[1]:
        raise TimingError(
            f"the {what}{path.method} profile leaves its path (legs {leg_err:.3g} mm, replay "
            f"{pos_err:.3g} mm, {ang_err:.3g} rad)"
        )
    return leg_err, pos_err, ang_err


def replay(
    robot: Robot, legs: np.ndarray, poses: np.ndarray, deltas: np.ndarray
) -> tuple[float, float]:
    """Forward kinematics of a profile's legs, each row from the previous row's set-point (as
    a controller would), against the path's poses; returns the largest errors (mm, rad)."""
    guess = np.vstack([poses[:1], poses[:-1]])
    guess_d = np.vstack([deltas[:1], deltas[:-1]])
    try:
        fk = forward_kinematics(robot, legs, guess, guess_d)
    except KinematicsError as exc:
        raise TimingError(f"replay of the profile failed: {exc}") from None
    err = fk.poses - poses
    return float(np.max(np.abs(err[:, :3]))), float(np.max(np.abs(err[:, 3:])))
