"""The time law of TOPP-RA's grid (s; ds/dt in 1/s, d2s/dt2 in 1/s^2) and its correction.

The law of toppra's ``ParametrizeConstAccel`` (constant d2s/dt2 between grid points) is the
time law. Between TOPP-RA's grid points it can overshoot the speed (mm/s) and acceleration
(mm/s^2) limits (TOPP-RA constrains it at the grid points only). Where the dense check
(:mod:`hybrid_opt.timing._dense`) finds it over a limit, the law is corrected locally
(:func:`_verified_law`): sdot is lowered at the knots of the offending intervals
(:func:`_correct_locally`), their neighbours are repaired where that puts them over a
limit, and everything is checked again; a uniform time stretch of TOPP-RA's law is the
fallback if that does not converge (``Profile.time_correction`` says which).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hybrid_opt.errors import TimingError
from hybrid_opt.timing._dense import FLAG_RTOL, _fill, _interval_ratios, _Rows
from hybrid_opt.timing._verify import MAX_ROWS, STRETCH_SAFETY

__all__ = ["DENSE_PER_PERIOD", "LOCAL_MARGIN", "LOCAL_ROUNDS", "MIN_KNOT_FACTOR", "UNIFORM_ROUNDS"]

#: the dense check: no two of its points of a grid interval further apart in the law's time
#: than the control period over this
DENSE_PER_PERIOD = 20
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

    The dense check (:mod:`hybrid_opt.timing._dense`) is the set of points of the leg cache
    (any point of the path is a check of the interval it is in, :func:`_row_ratios`),
    filled (:func:`_fill`) so that no two consecutive points of a grid interval are more
    than 1 / (DENSE_PER_PERIOD rate) apart in the law's time, and refined where the law
    curves near a limit; every knot is one, with both its intervals' accelerations.
    Intervals over a limit (by more than :data:`FLAG_RTOL`) are slowed, with their
    neighbours as the slowing requires (:func:`_correct_locally`); the law is checked
    again on the filled points (new ones only where the law changed) and at its control
    periods (evaluated once the dense check passes; they join the dense check), at most
    :data:`LOCAL_ROUNDS` times. If that does not converge, TOPP-RA's law is stretched
    uniformly instead, at most :data:`UNIFORM_ROUNDS` times.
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
        # that stretch, and the dense check's size stays bounded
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
