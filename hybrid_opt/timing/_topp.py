"""TOPP-RA (time-optimal path parameterisation by reachability analysis) in numpy.

The algorithm of Pham and Pham ("A new approach to time-optimal path parameterization based
on reachability analysis", IEEE T-RO 2018), as toppra implements it for a path's actuator
speed and acceleration limits with the *interpolation* discretisation, on a fixed grid
``0 = s_0 < ... < s_N = 1``. The state of stage i is ``x_i = (ds/dt)^2`` at ``s_i``, its
control ``u_i = d2s/dt2`` on ``[s_i, s_{i+1}]``, with ``x_{i+1} = x_i + 2 (s_{i+1} - s_i)
u_i``. Stage i's constraints are

- the speed limits at ``s_i``: ``|l'_j(s_i)| sqrt(x_i) <= v_j`` and ``sqrt(x_i) <= s_cap``
  (a cap on ds/dt where the legs hardly move), ``x_i >= 0``;
- the acceleration limits at ``s_i`` and, through ``x_{i+1}``, at ``s_{i+1}``:
  ``|l'_j(s) u + l''_j(s) x(s)| <= a_j``;
- optional second-order rows, ``|A_r(s) u + B_r(s) x(s) + C_r(s)| <= F_r`` at the same
  points (a leg's force under a moving load: ``C`` its static force, ``F`` its cap), whose
  intervals of u are offset by ``C / A``; the path must be feasible at rest (``|C| <= F``).

The backward pass computes the controllable sets ``K_i`` (the x from which the path can be
followed to rest, ``K_N = {0}``): each is the projection on x of a polygon in (u, x), found
exactly by eliminating u (each limit is an interval of u moving with x, and intervals of
one variable meet when every two of them do: Fourier-Motzkin), the pairs that do not
involve ``K_{i+1}`` for all stages at once. The forward pass takes the largest u at each
stage from ``x_0 = 0``.

Why not toppra itself: importing it imports ``scipy.interpolate`` and
``matplotlib.pyplot`` (0.87 s of CPU in a fresh process against 0.11 s for the timing
stage now, one run of ``hybrid-opt bench speed``: more than the timing of a path), and it
is only this computation that the timing stage used of it. toppra stays the tests'
reference (:func:`hybrid_opt.testing.toppra_reference`): the same grid gives the same
controllable sets, and durations agree within toppra's own safety factor (it lowers each
forward step by 0.01 %).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

__all__ = ["ToppCode", "ToppResult", "topp_ra"]

#: relative tolerance of the comparisons between bounds (of x in the backward pass, of u in
#: the forward pass, scaled by the bounds' own size)
TOL = 1e-12
#: a limit's row is taken as free of u where ``|P| <= FREE * |Q|`` (its u term is ~1e-12
#: of its x term: u would have to be 1e9 times x for it to matter)
FREE = 1e-12
#: attempts to lower a stage's state when rounding leaves it outside its polygon by more
#: than the rounding of its bounds (not seen on the problem suite, nor at 64,001 points)
MAX_TRIES = 10
#: stages whose Fourier-Motzkin pairs are formed at once (bounds the memory to ~50 MB)
CHUNK = 2000


class ToppCode(enum.Enum):
    """How :func:`topp_ra` ended; each value is its message (toppra's return-code pattern)."""

    OK = "ok"
    UNCONTROLLABLE = "no speed profile can start from rest and stop at the end"
    FORWARD_FAILED = "the forward pass left the controllable sets (rounding)"
    NOT_FINITE = "the path's derivatives or the limits are not finite (or not positive)"
    UNBOUNDED = "ds/dt is unbounded where no leg moves (no s_cap)"


@dataclass(frozen=True)
class ToppResult:
    """The outcome of :func:`topp_ra`.

    Attributes
    ----------
    code : ToppCode
    sd : np.ndarray or None, shape (N + 1,)
        ds/dt at the grid points, 1/s (s is the path parameter in [0, 1]); None unless OK.
    stage : int or None
        The stage where it failed (None when OK).
    controllable : np.ndarray or None, shape (N + 1, 2)
        The controllable sets of x = (ds/dt)^2, 1/s^2 (NaN from a failed stage back; None
        when the inputs were refused before the backward pass: NOT_FINITE, UNBOUNDED).
    """

    code: ToppCode
    sd: np.ndarray | None = None
    stage: int | None = None
    controllable: np.ndarray | None = None

    @property
    def ok(self) -> bool:
        return self.code is ToppCode.OK


@dataclass(frozen=True)
class _Stages:
    """Stage i's limits as intervals of u that move with x: a limit at ``s_i`` (and at
    ``s_{i+1}``), ``|P u + Q x + K| <= a``, is ``u in [-m x - c - h, -m x - c + h]`` with
    slope ``m = Q / P``, offset ``c = K / P`` (0 for the legs' accelerations) and half-width
    ``h = a / |P|``; shape (N, R), R = 2 J (+ 2 rows per extra limit)."""

    m: np.ndarray
    h: np.ndarray
    x_hi: np.ndarray  # (N,): x's bound from stage i's own limits (speed, and u-free rows)
    ds: np.ndarray  # (N,)
    c: np.ndarray  # (N, R)


def _stages(grid, dl, ddl, v_max, a_max, s_cap, extra=None) -> _Stages:
    ds = np.diff(grid)
    a = np.asarray(a_max, dtype=float)
    two = 2 * ds[:, None]
    big_p = [dl[:-1], dl[1:] + two * ddl[1:]]
    big_q = [ddl[:-1], ddl[1:]]
    bound = [a, a]
    offset = [np.zeros_like(dl[:-1]), np.zeros_like(dl[1:])]
    if extra is not None:
        ea, eb, ec, ef = extra
        big_p += [ea[:-1], ea[1:] + two * eb[1:]]
        big_q += [eb[:-1], eb[1:]]
        bound += [ef, ef]
        offset += [ec[:-1], ec[1:]]
    big_p, big_q, big_k = np.hstack(big_p), np.hstack(big_q), np.hstack(offset)
    a2 = np.concatenate(bound)[None, :]
    # a row without u, |Q x + K| <= a; also where P is negligible beside Q (its m = Q / P
    # and h = a / |P| would be ~1e16 and h - m x, at the ends of K, a difference of huge
    # numbers)
    free = np.abs(big_p) <= FREE * np.abs(big_q)
    with np.errstate(divide="ignore", invalid="ignore"):
        m = np.where(free, 0.0, big_q / big_p)
        h = np.where(free, np.inf, a2 / np.abs(big_p))
        c = np.where(free | (big_k == 0), 0.0, big_k / big_p)
        rate = np.max(np.abs(dl) / np.asarray(v_max, dtype=float), axis=1)
        x_speed = np.minimum(1.0 / rate**2, float(s_cap) ** 2)
        room = a2 - np.sign(big_q) * big_k
        x_free = np.min(np.where(free, room / np.abs(big_q), np.inf), axis=1)
    x_hi = np.minimum(np.minimum(x_speed[:-1], x_free), _pairs_bound(m, h, c))
    return _Stages(m, h, x_hi, ds, c)


def _pairs_bound(m: np.ndarray, h: np.ndarray, c: np.ndarray) -> np.ndarray:
    """The largest x at which every two of a stage's u intervals meet (then all do: they
    are intervals of one variable), shape (N,): intervals j and k meet while ``(m_k - m_j)
    x <= h_j + h_k + c_j - c_k`` for both orders. At x = 0 every interval holds u = 0 when
    the offsets are feasible at rest (``|c| <= h``)."""
    out = np.full(m.shape[0], np.inf)
    for lo in range(0, m.shape[0], CHUNK):
        mc, hc, cc = m[lo : lo + CHUNK], h[lo : lo + CHUNK], c[lo : lo + CHUNK]
        gap = mc[:, None, :] - mc[:, :, None]  # [j, k] = m_k - m_j
        room = hc[:, :, None] + hc[:, None, :] + cc[:, :, None] - cc[:, None, :]
        with np.errstate(divide="ignore", invalid="ignore"):
            bound = np.where(gap > 0, room / gap, np.inf)
        out[lo : lo + CHUNK] = np.min(np.where(np.isnan(bound), np.inf, bound), axis=(1, 2))
    return out


def _controllable_sets(st: _Stages) -> tuple[np.ndarray, int | None]:
    """The backward pass: ``K`` (N + 1, 2) of x = (ds/dt)^2 (1/s^2) and the stage where a
    set came out empty (None if none did; K is then NaN from there back).

    With ``K_{i+1} = [k_lo, k_hi]``, the u of stage i must also keep ``x + 2 ds u`` in it:
    ``u in [(k_lo - x) / (2 ds), (k_hi - x) / (2 ds)]``; this interval meets limit j's while
    ``g x >= k_lo - 2 ds h`` and ``g x <= k_hi + 2 ds h``, with ``g = 1 - 2 ds m``."""
    n = len(st.ds)
    k = np.full((n + 1, 2), np.nan)
    k[n] = 0.0
    # the offset c moves limit j's interval: its upper end is h - c - m x, its lower one
    # -h - c - m x, so the bounds through K_{i+1}'s upper end use h + c, through its lower
    # end h - c (both 2 ds h when c = 0)
    two_up = 2 * st.ds[:, None] * (st.h + st.c)
    two_dn = 2 * st.ds[:, None] * (st.h - st.c)
    g = 1.0 - 2 * st.ds[:, None] * st.m
    pos, neg = g > 0, g < 0
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = np.where(pos | neg, 1.0 / g, 0.0)
        # each bound as c0 + c_hi * k_hi + c_lo * k_lo: upper bounds in row 0, lower in row 1
        c0 = np.stack(
            [
                np.hstack(
                    [np.where(pos, two_up * inv, np.inf), np.where(neg, -two_dn * inv, np.inf)]
                ),
                np.hstack(
                    [np.where(pos, -two_dn * inv, -np.inf), np.where(neg, two_up * inv, -np.inf)]
                ),
            ],
            axis=1,
        )  # (N, 2, 2R)
    zero = np.zeros_like(inv)
    c_hi = np.stack(
        [np.hstack([np.where(pos, inv, 0.0), zero]), np.hstack([zero, np.where(neg, inv, 0.0)])],
        axis=1,
    )
    c_lo = np.stack(
        [np.hstack([zero, np.where(neg, inv, 0.0)]), np.hstack([np.where(pos, inv, 0.0), zero])],
        axis=1,
    )
    flat = ~(pos | neg)  # g = 0: needs k_lo <= 2 ds (h - c)
    any_flat = flat.any(axis=1)
    for i in range(n - 1, -1, -1):
        klo, khi = k[i + 1]
        b = c0[i] + c_hi[i] * khi + c_lo[i] * klo
        hi = min(st.x_hi[i], float(b[0].min()))
        lo = max(0.0, float(b[1].max()))
        if any_flat[i] and np.any(klo > two_dn[i][flat[i]] * (1 + TOL)):
            return k, i
        if not lo <= hi + TOL * max(1.0, hi):
            return k, i
        k[i] = (min(lo, hi), hi)
    return k, None


def refused_inputs(dl, ddl, v_max, a_max, s_cap, extra) -> ToppResult | None:
    """The failure :func:`topp_ra` returns before any work (non-finite leg derivatives or
    rows, limits not > 0), or None. Every engine refuses the same inputs with the same codes."""
    finite = np.isfinite(dl).all(axis=1) & np.isfinite(ddl).all(axis=1)
    if not finite.all():
        return ToppResult(ToppCode.NOT_FINITE, stage=int(np.argmin(finite)))
    limits = np.concatenate([np.ravel(v_max), np.ravel(a_max)]).astype(float)
    if not (np.all(np.isfinite(limits)) and np.all(limits > 0)) or not s_cap > 0:
        return ToppResult(ToppCode.NOT_FINITE, stage=0)
    if extra is not None:
        if not all(np.all(np.isfinite(e)) for e in extra) or not np.all(extra[3] > 0):
            return ToppResult(ToppCode.NOT_FINITE, stage=0)
    return None


def topp_ra(grid, dl, ddl, v_max, a_max, s_cap: float = np.inf, extra=None) -> ToppResult:
    """The time-optimal rest-to-rest ds/dt on ``grid`` under the legs' speed and
    acceleration limits (TOPP-RA, interpolation discretisation).

    Parameters
    ----------
    grid : np.ndarray, shape (N + 1,)
        Increasing path parameters from 0 to 1.
    dl, ddl : np.ndarray, shape (N + 1, J)
        The legs' first and second derivatives in s at the grid points, mm and mm.
    v_max, a_max : np.ndarray, shape (J,)
        Speed (mm/s) and acceleration (mm/s^2) limits, positive.
    s_cap : float
        An upper bound on ds/dt, 1/s (where no leg moves, nothing else bounds it).
    extra : tuple (A, B, C, F), optional
        Second-order limits ``|A u + B x + C| <= F`` at the grid points: A, B, C of shape
        (N + 1, R) and F (R,) positive (a leg's force under a moving load, N: A and B in
        N s^2, C the static force, F its cap); ``|C| <= F`` is needed.

    Returns
    -------
    ToppResult
        ds/dt at the grid points (1/s), or the code and stage of the failure.
    """
    grid = np.asarray(grid, dtype=float)
    dl, ddl = np.asarray(dl, dtype=float), np.asarray(ddl, dtype=float)
    if extra is not None:
        extra = tuple(np.asarray(e, dtype=float) for e in extra)
    bad = refused_inputs(dl, ddl, v_max, a_max, s_cap, extra)
    if bad is not None:
        return bad
    st = _stages(grid, dl, ddl, v_max, a_max, s_cap, extra)
    if not np.all(np.isfinite(st.x_hi)):
        return ToppResult(ToppCode.UNBOUNDED, stage=int(np.argmin(np.isfinite(st.x_hi))))
    k, failed = _controllable_sets(st)
    if failed is not None or k[0, 0] > TOL:
        return ToppResult(ToppCode.UNCONTROLLABLE, stage=failed or 0, controllable=k)
    n = len(st.ds)
    xs = np.zeros(n + 1)
    for i in range(n):
        two = 2 * st.ds[i]
        m, h, c = st.m[i], st.h[i], st.c[i]
        x = xs[i]
        for _ in range(MAX_TRIES + 1):
            mx = m * x + c
            u_hi = min(float((h - mx).min()), (k[i + 1, 1] - x) / two)
            u_lo = max(float((-h - mx).max()), (k[i + 1, 0] - x) / two)
            if u_lo <= u_hi:
                break
            # the bounds carry the rounding of h - m x and of (k - x) / (2 ds): within it,
            # x is on the polygon's edge and u_hi is the answer
            scale = float((h + np.abs(mx)).max()) + (abs(k[i + 1, 1]) + abs(x)) / two
            if u_lo - u_hi <= TOL * scale:
                break
            x = max(x - 1e-8, 0.999 * x)  # outside by more: a little slower, as toppra does
        else:
            return ToppResult(ToppCode.FORWARD_FAILED, stage=i, controllable=k)
        xs[i] = x
        xs[i + 1] = min(k[i + 1, 1], max(k[i + 1, 0], x + two * u_hi))
    return ToppResult(ToppCode.OK, sd=np.sqrt(xs), controllable=k)
