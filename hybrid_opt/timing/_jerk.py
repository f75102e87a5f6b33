"""Jerk-limited time-optimal actuator profiles along a certified path (issue 11).

TOPP-RA (:mod:`hybrid_opt.timing._profile`) gives the fastest law under speed and acceleration
limits; its acceleration jumps between the limits. This stage keeps the same geometric
path ``l(s)``, s = u in [0, 1], and finds a law that honours a jerk limit too, with a CasADi
NLP (IPOPT) seeded from TOPP-RA's law.

The NLP lives on a fixed grid of s, ``s_k = k / N``. Its variables are, at every node, the
phase-plane state ``sdot_k`` (= sqrt(b_k), b = sdot^2) and ``sddot_k``, and on every
interval its duration ``T_k`` and a constant ``sdddot_k`` (so ``d sddot / ds = sdddot /
sdot``). The state is integrated exactly over each interval,

    s_{k+1} - s_k = sdot_k T + sddot_k T^2 / 2 + sdddot_k T^3 / 6,
    sdot_{k+1} = sdot_k + sddot_k T + sdddot_k T^2 / 2,   sddot_{k+1} = sddot_k + sdddot_k T,

so a start from rest (``sdot = sddot = 0``, where ``d sddot / ds`` is unbounded) costs a
finite time. At every node the leg speed ``l' sdot``, acceleration ``l'' sdot^2 + l' sddot``
and, at both ends of every interval, the jerk ``l''' sdot^3 + 3 l'' sdot sddot + l' sdddot``
(= sqrt(b) (l''' b + 3 l'' sddot + l' d sddot/ds)) are bounded, with ``l'''`` taken on the
interval's own side of a node (the B-spline Delta of the optimal planner and the greedy
spline have a piecewise-constant third derivative). The limits are tightened by
:data:`NLP_MARGIN`; the speed limit of s itself (TOPP-RA's cap on ds/dt) stays. The
objective is the sum of the durations plus a small smoothing term (:data:`SMOOTHING`), and
the seed is TOPP-RA's law smoothed, projected onto the exact integration (rest start and
stop included) and slowed until it is feasible (:func:`_seed`).

The profile written is the C2 law through the NLP's nodes (a quintic Hermite polynomial in
time on every interval: ``s``, ``sdot`` and ``sddot`` continuous, exact rest at both ends),
verified like TOPP-RA's: speed, acceleration and jerk within the limits (relative
:data:`~hybrid_opt.timing._profile.LIMIT_RTOL`) at every control period and on a dense grid of the
law's time (20x the control rate, every knot and the instant before it), after a uniform
time stretch if needed (speed / k, acceleration / k^2, jerk / k^3); legs on the certified
path; a replay through forward kinematics.
"""

from __future__ import annotations

import time
import warnings
import weakref
from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from hybrid_opt.errors import TimingError

if TYPE_CHECKING:
    from hybrid_opt.kinematics import Robot
    from hybrid_opt.paths import PlannedPath
    from hybrid_opt.problem import Problem
    from hybrid_opt.timing._profile import Profile

__all__ = [
    "JERK_INTERVALS",
    "NLP_MARGIN",
    "JerkLaw",
    "jerk_intervals",
    "jerk_limited_profile",
    "leg_derivatives3",
    "solve_jerk_law",
]

#: grid intervals of the NLP along s: at least this many, and 2 per planning interval
JERK_INTERVALS = 200
JERK_PER_INTERVAL = 2
#: the NLP's limits are this fraction below the true ones, so that the law between its
#: nodes stays within them (the final uniform stretch absorbs any overshoot left)
NLP_MARGIN = 0.01
#: one-sided evaluation of l''' at a node, in s (the path's third derivative may jump there)
SIDE_EPS = 1e-9
#: the s coordinate's own acceleration and jerk limits, as multiples of its speed cap over
#: the time constant ``S_TIME_CONSTANT * duration_lower_bound_s``: where no leg moves with s
#: (the ends of a septic path) they keep the NLP well scaled; no leg's limit depends on them
S_TIME_CONSTANT = 0.02
#: weight of the smoothing term of the objective, the mean square of the jumps of the leg
#: jerk (l' sdddot over j_max) between intervals, against the duration (relative to the
#: seed's); without it the jerk chatters between intervals where no limit binds (a
#: time-optimal law is not unique there)
SMOOTHING = 1e-2
#: the seed's start and stop are this fraction of the fastest of s itself (see _seed)
SEED_RAMP = 0.25
#: the seed's b = sdot^2 is smoothed over this many nodes on each side (see _seed)
SEED_SMOOTHING = 4
#: Gauss-Newton steps (at most) and the largest scaled residual left when the seed is
#: projected onto the NLP's integration equalities (see _project_seed)
SEED_PROJECTION_STEPS = 20
SEED_PROJECTION_TOL = 1e-10
IPOPT_OPTIONS = {
    "ipopt.print_level": 0,
    "ipopt.sb": "yes",
    "print_time": False,
    "ipopt.max_iter": 500,
    "ipopt.tol": 1e-8,
    "ipopt.constr_viol_tol": 1e-10,
    "ipopt.mu_strategy": "adaptive",
    "ipopt.linear_solver": "mumps",
    "ipopt.mumps_pivot_order": 0,
}

_DERIV3: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def jerk_intervals(samples: int) -> int:
    """NLP grid intervals for a path planned at ``samples`` samples."""
    return max(JERK_INTERVALS, JERK_PER_INTERVAL * (samples - 1))


def leg_derivatives3(robot: Robot, path: PlannedPath, s) -> tuple[np.ndarray, ...]:
    """Legs along a path and their first three derivatives in s = u.

    Parameters
    ----------
    robot : Robot
    path : PlannedPath
        With ``derivatives(u, 3)`` (see :func:`hybrid_opt.paths.offset_path`).
    s : array_like, shape (M,)
        In [0, 1].

    Returns
    -------
    l, dl, ddl, dddl : np.ndarray, shape (M, 9)
        mm, mm, mm, mm (per unit of s to the power 0..3).

    Raises
    ------
    TimingError
        The path has no third derivative in u.
    """
    fn = _DERIV3.get(robot)
    if fn is None:
        from hybrid_opt.kinematics import leg_derivatives3_function

        fn = _DERIV3.setdefault(robot, leg_derivatives3_function(robot.geometry))
    if path.derivatives is None:
        raise TimingError(f"the {path.method} path has no third derivative in u")
    try:
        q = path.derivatives(np.clip(np.asarray(s, dtype=float), 0.0, 1.0), 3)
    except (TypeError, ValueError) as exc:
        raise TimingError(
            f"the {path.method} path has no third derivative in u ({exc}): no jerk limit can be "
            "applied to it"
        ) from None
    out = fn(*(np.asarray(x, float).T for x in q))
    return tuple(np.asarray(o).T for o in out)


# --- the law: quintic Hermite in time through the NLP's nodes -----------------------------


@dataclass(frozen=True)
class JerkLaw:
    """A C2 time law s(t) through nodes ``(ts_k, s_k, sdot_k, sddot_k)``, quintic in t on
    every interval.

    Attributes
    ----------
    ts : np.ndarray, shape (N + 1,)
        Knot times, s.
    s, sd, sdd : np.ndarray, shape (N + 1,)
        Path parameter, its first (1/s) and second (1/s^2) time derivatives at the knots.
    """

    ts: np.ndarray
    s: np.ndarray
    sd: np.ndarray
    sdd: np.ndarray

    @property
    def duration(self) -> float:
        return float(self.ts[-1])

    def __call__(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """s, sdot, sddot, sdddot at times t in [0, duration] (1, 1/s, 1/s^2, 1/s^3); the
        jerk at a knot is the one of the interval that starts there."""
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.duration)
        k = np.clip(np.searchsorted(self.ts, t, side="right") - 1, 0, len(self.ts) - 2)
        T = self.ts[k + 1] - self.ts[k]
        x = (t - self.ts[k]) / T
        p0, p1 = self.s[k], self.s[k + 1]
        v0, v1 = self.sd[k] * T, self.sd[k + 1] * T
        a0, a1 = self.sdd[k] * T**2, self.sdd[k + 1] * T**2
        # quintic Hermite: p(x) = sum c_j x^j with p, p', p'' given at x = 0 and 1
        d = p1 - p0 - v0 - a0 / 2
        e = v1 - v0 - a0
        f = a1 - a0
        c3 = 10 * d - 4 * e + f / 2
        c4 = -15 * d + 7 * e - f
        c5 = 6 * d - 3 * e + f / 2
        s = p0 + x * (v0 + x * (a0 / 2 + x * (c3 + x * (c4 + x * c5))))
        ds = v0 + x * (a0 + x * (3 * c3 + x * (4 * c4 + x * 5 * c5)))
        dds = a0 + x * (6 * c3 + x * (12 * c4 + x * 20 * c5))
        ddds = 6 * c3 + x * (24 * c4 + x * 60 * c5)
        return np.clip(s, 0.0, 1.0), ds / T, dds / T**2, ddds / T**3


# --- the NLP --------------------------------------------------------------------------------


def _seed(grid, sd, nodes, s_cap, coeffs=None, limits=None, width: int = SEED_SMOOTHING):
    """The NLP's initial point from TOPP-RA's law (its grid and sdot there): b = sdot^2
    smoothed over ``width`` nodes on each side, projected onto the NLP's exact integration
    (:func:`_project_seed`; with trapezoidal durations a start from rest is far off it),
    then slowed down uniformly (sdot / k, sddot / k^2, sdddot / k^3, durations x k, which
    keeps the integration exact) until every constraint of the NLP holds at the nodes with
    room to spare, so that IPOPT starts inside the feasible set.

    ``coeffs`` = (l', l'', l''' after each node), each (N + 1, 9) mm, and ``limits`` =
    (v_max, a_max, j_max, s acceleration, s jerk) give the constraints; without them the
    smoothed and projected law is returned as it is.
    """
    b = np.minimum(np.interp(nodes, grid, np.asarray(sd, float) ** 2), s_cap**2)
    if limits is not None:
        # near the ends, no faster than s itself can start from rest (and stop) at its own
        # jerk and acceleration limits: b <= (sj^2 / 4) (6 d / sj)^(4/3) and 2 sa d, d the
        # distance in s to the nearer end (TOPP-RA's law jumps to its ds/dt cap there)
        sa, sj = limits[3], limits[4]
        d = np.minimum(nodes - nodes[0], nodes[-1] - nodes)
        ramp = np.minimum(sj**2 / 4 * (6 * d / sj) ** (4 / 3), 2 * sa * d)
        b = np.minimum(b, SEED_RAMP * ramp)
    if width > 0:
        kernel = np.bartlett(2 * width + 3)[1:-1]
        kernel /= kernel.sum()
        b = np.convolve(np.pad(b, width, mode="edge"), kernel, mode="valid")
    b[0] = b[-1] = 0.0
    h = np.diff(nodes)
    x = np.sqrt(np.maximum(b, 0.0))
    a = np.empty_like(x)
    a[1:-1] = (b[2:] - b[:-2]) / (2 * (h[1:] + h[:-1]))
    a[0] = a[-1] = 0.0
    T = 2 * h / np.maximum(x[1:] + x[:-1], 1e-9)
    u = np.diff(a) / T
    # the trapezoidal durations and the differenced sddot do not satisfy the exact
    # integration, least of all on the first and last intervals (a start from rest covers
    # its interval in 3 h / sdot_1, not 2 h / sdot_1): IPOPT started from there may stray
    # into its restoration phase and report the problem infeasible, depending on which way
    # the path runs; the projection keeps the seed on the equalities, and the uniform slow
    # down below keeps it there (x / k, a / k^2, u / k^3, T k satisfy them too)
    x, a, u, T = _project_seed(x, a, u, T, nodes)
    if coeffs is not None:
        dl, ddl, d3 = coeffs
        v_max, a_max, j_max, sa, sj = limits
        vr = np.max(np.abs(dl * x[:, None]) / v_max)
        ar = np.max(np.abs(ddl * (x**2)[:, None] + dl * a[:, None]) / a_max)
        jerk = d3[:-1] * (x[:-1] ** 3)[:, None] + 3 * ddl[:-1] * (x * a)[:-1, None]
        jr = np.max(np.abs(jerk + dl[:-1] * u[:, None]) / j_max)
        ar = max(ar, np.max(np.abs(a)) / sa)
        jr = max(jr, np.max(np.abs(u)) / sj)
        k = max(vr, np.sqrt(ar), np.cbrt(jr), 1.0) / (1.0 - 2 * NLP_MARGIN)
        x, a, u, T = x / k, a / k**2, u / k**3, T * k
    return x, a, u, T


def _scales(x: np.ndarray, T: np.ndarray):
    """The NLP's per-node scales of sdot and sddot, per-interval scales of sdddot and of the
    durations, from a seed's sdot (N + 1) and durations (N)."""
    xs = np.maximum(np.abs(x), 1e-3 * max(float(np.max(np.abs(x))), 1e-6))
    xs = np.maximum(xs, np.concatenate([xs[1:], xs[-1:]]))
    xs = np.maximum(xs, np.concatenate([xs[:1], xs[:-1]]))
    Ts = np.maximum(T, 1e-9)
    Tn = np.concatenate([Ts[:1], Ts])  # a time scale per node
    As = xs / np.minimum(Tn, np.concatenate([Ts, Ts[-1:]])) / 4
    us = np.maximum(As[:-1], As[1:]) / Ts
    return xs, As, us, Ts


def _integration(x, a, u, T, h):
    """The NLP's integration equalities (3 N: distance, sdot, sddot) and their sparse
    Jacobian in (x, a, u, T)."""
    from scipy import sparse

    n = len(T)
    x0, a0, x1, a1 = x[:-1], a[:-1], x[1:], a[1:]
    g = np.concatenate(
        [
            x0 * T + a0 * T**2 / 2 + u * T**3 / 6 - h,
            x0 + a0 * T + u * T**2 / 2 - x1,
            a0 + u * T - a1,
        ]
    )
    k = np.arange(n)
    ix, ia, iu, it = 0, n + 1, 2 * n + 2, 3 * n + 2
    one = np.ones(n)
    # (row, column, value) of the three rows of every interval
    entries = [
        (k, ix + k, T),
        (k, ia + k, T**2 / 2),
        (k, iu + k, T**3 / 6),
        (k, it + k, x0 + a0 * T + u * T**2 / 2),
        (n + k, ix + k, one),
        (n + k, ia + k, T),
        (n + k, ix + k + 1, -one),
        (n + k, iu + k, T**2 / 2),
        (n + k, it + k, a0 + u * T),
        (2 * n + k, ia + k, one),
        (2 * n + k, ia + k + 1, -one),
        (2 * n + k, iu + k, T),
        (2 * n + k, it + k, u),
    ]
    rows, cols, vals = (np.concatenate(c) for c in zip(*entries, strict=True))
    return g, sparse.csr_matrix((vals, (rows, cols)), shape=(3 * n, 4 * n + 2))


def _project_seed(x, a, u, T, nodes):
    """The nearest point (in the NLP's scaled variables, minimum-norm Gauss-Newton steps) to
    a seed that satisfies the NLP's integration equalities exactly, rest at both ends kept;
    the seed as it is if that fails (no convergence, sdot < 0 or a duration <= 0)."""
    from scipy import sparse
    from scipy.sparse.linalg import spsolve

    n = len(T)
    if n < 2 or not np.all(np.isfinite(np.concatenate([x, a, u, T]))):
        return x, a, u, T
    h = np.diff(nodes)
    xs, As, us, Ts = _scales(x, T)
    scale = np.concatenate([xs, As, us, Ts])
    rows = np.concatenate([h, xs[1:], As[1:]])  # the NLP's normalisation of the rows
    free = np.ones(4 * n + 2, dtype=bool)
    free[[0, n, n + 1, 2 * n + 1]] = False  # rest to rest
    v = np.concatenate([x, a, u, T])
    cuts = [n + 1, 2 * n + 2, 3 * n + 2]
    for _ in range(SEED_PROJECTION_STEPS):
        g, J = _integration(*np.split(v, cuts), h)
        g = g / rows
        if not np.all(np.isfinite(g)):
            break
        if np.max(np.abs(g)) <= SEED_PROJECTION_TOL:
            xp, ap, up, Tp = np.split(v, cuts)
            if np.all(xp >= 0.0) and np.all(Tp > 0.0):
                return xp, ap, up, Tp
            break
        Jf = (sparse.diags(1.0 / rows) @ J @ sparse.diags(scale)).tocsc()[:, free]
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore")  # a singular system: the residual check catches it
            y = spsolve((Jf @ Jf.T).tocsc(), g)
        step = np.zeros_like(v)
        step[free] = -(Jf.T @ y)
        v = v + step * scale
    return x, a, u, T


#: per-interval parameters of the mapped constraint function: scales (6), h, 1 / (the s
#: coordinate's acceleration and jerk limits) (2), then the nine legs' coefficients, each
#: divided by its tightened limit: l' and l'' over a_max at the first node; l', l'' and l'''
#: (after the node) at the first node and l', l'' and l''' (before the node) at the second,
#: over j_max
_N_PAR = 9 + 8 * 9
_SOLVERS: dict = {}


def _interval_function() -> ca.Function:
    """The constraints of one interval, in the NLP's scaled variables: the exact integration
    (3 equalities), the nine legs' acceleration at its first node and jerk at both its ends,
    and the s coordinate's own acceleration and jerk (2), each normalised to [-1, 1]."""
    X0, A0, X1, A1, U, T = (ca.SX.sym(n) for n in ("x0", "a0", "x1", "a1", "u", "T"))
    p = ca.SX.sym("p", _N_PAR)
    xs0, as0, xs1, as1, us, ts, h, sa_inv, sj_inv = (p[k] for k in range(9))
    a1c, a2c, j1a, j2a, j3a, j1b, j2b, j3b = (p[9 + 9 * k : 18 + 9 * k] for k in range(8))
    x0, a0, x1, a1, u, t = xs0 * X0, as0 * A0, xs1 * X1, as1 * A1, us * U, ts * T
    eq = ca.vertcat(
        (x0 * t + a0 * t**2 / 2 + u * t**3 / 6 - h) / h,
        (x0 + a0 * t + u * t**2 / 2 - x1) / xs1,
        (a0 + u * t - a1) / as1,
    )
    acc = a2c * x0**2 + a1c * a0
    jr = j3a * x0**3 + 3 * j2a * x0 * a0 + j1a * u
    jl = j3b * x1**3 + 3 * j2b * x1 * a1 + j1b * u
    out = ca.vertcat(eq, acc, jr, jl, a0 * sa_inv, u * sj_inv)
    return ca.Function("jerk_interval", [X0, A0, X1, A1, U, T, p], [out])


def _solver(n: int):
    """The NLP for ``n`` intervals, built once per size (the path enters as parameters)."""
    if n in _SOLVERS:
        return _SOLVERS[n]
    f = _interval_function().map(n, "serial")
    X, A = ca.MX.sym("x", n + 1), ca.MX.sym("a", n + 1)
    U, T = ca.MX.sym("u", n), ca.MX.sym("T", n)
    P = ca.MX.sym("p", _N_PAR, n)
    wt = ca.MX.sym("wt", n)  # the objective's weights: the durations' scales / their sum
    us, rw = ca.MX.sym("us", n), ca.MX.sym("rw", n - 1)  # sdddot's scales, smoothing weights
    g = f(X[:-1].T, A[:-1].T, X[1:].T, A[1:].T, U.T, T.T, P)
    du = us[1:] * U[1:] - us[:-1] * U[:-1]
    nlp = {
        "x": ca.vertcat(X, A, U, T),
        "p": ca.vertcat(ca.vec(P), wt, us, rw),
        "f": ca.dot(wt, T) + ca.sumsqr(rw * du),
        "g": ca.vec(g),
    }
    _SOLVERS[n] = ca.nlpsol("jerk", "ipopt", nlp, {**IPOPT_OPTIONS, "expand": True})
    return _SOLVERS[n]


def solve_jerk_law(
    dl: np.ndarray,
    ddl: np.ndarray,
    dddl_right: np.ndarray,
    dddl_left: np.ndarray,
    v_max: np.ndarray,
    a_max: np.ndarray,
    j_max: np.ndarray,
    s_limits: tuple[float, float, float],
    seed: tuple[np.ndarray, ...],
    nodes: np.ndarray,
    margin: float = NLP_MARGIN,
) -> tuple[JerkLaw, dict]:
    """Solve the jerk-limited NLP on a fixed grid of s.

    Parameters
    ----------
    dl, ddl : np.ndarray, shape (N + 1, 9)
        ``l'`` and ``l''`` at the nodes, mm.
    dddl_right, dddl_left : np.ndarray, shape (N + 1, 9)
        ``l'''`` just after and just before each node, mm.
    v_max, a_max, j_max : np.ndarray, shape (9,)
        mm/s, mm/s^2, mm/s^3.
    s_limits : (float, float, float)
        Speed, acceleration and jerk limits of s itself (1/s, 1/s^2, 1/s^3).
    seed : (x, a, u, T)
        Initial sdot (N + 1), sddot (N + 1), sdddot (N) and durations (N).
    nodes : np.ndarray, shape (N + 1,)
        The grid of s, from 0 to 1.
    margin : float
        The limits are tightened by this fraction.

    Returns
    -------
    law : JerkLaw
    info : dict
        ``status``, ``iterations``, ``solve_time_s`` (IPOPT, wall clock), ``solve_cpu_s``
        (the same in this process's CPU time: on a shared machine, what an idle one would
        take, roughly), ``build_time_s`` (the NLP's
        parameters, and the NLP itself the first time a grid size is used).

    Raises
    ------
    TimingError
        IPOPT did not converge (its status is in the message).
    """
    t0 = time.perf_counter()
    n = len(nodes) - 1
    x0, a0, u0, T0 = seed
    # per-node scales from the seed (the ends, where s moves fast, differ from the middle by
    # orders of magnitude)
    xs, As, us, Ts = _scales(x0, T0)
    lim = 1.0 - margin
    sv, sa, sj = s_limits
    par = np.empty((_N_PAR, n))
    par[:9] = [
        xs[:-1],
        As[:-1],
        xs[1:],
        As[1:],
        us,
        Ts,
        np.diff(nodes),
        np.full(n, 1.0 / sa),
        np.full(n, 1.0 / sj),
    ]
    la, lj = lim * a_max, lim * j_max
    blocks = [
        dl[:-1] / la,
        ddl[:-1] / la,
        dl[:-1] / lj,
        ddl[:-1] / lj,
        dddl_right[:-1] / lj,
        dl[1:] / lj,
        ddl[1:] / lj,
        dddl_left[1:] / lj,
    ]
    for k, blk in enumerate(blocks):
        par[9 + 9 * k : 18 + 9 * k] = blk.T
    # the speed limit is a bound on sdot at each node
    with np.errstate(divide="ignore"):
        x_cap = np.min(lim * v_max / np.abs(dl), axis=1)
    x_cap = np.minimum(x_cap, sv)
    lbx = np.concatenate([np.zeros(n + 1), np.full(2 * n + 1, -np.inf), 1e-9 / Ts])
    ubx = np.concatenate([x_cap / xs, np.full(3 * n + 1, np.inf)])
    for j in (0, n):  # rest to rest
        lbx[j] = ubx[j] = lbx[n + 1 + j] = ubx[n + 1 + j] = 0.0
    w0 = np.concatenate([x0 / xs, a0 / As, u0 / us, T0 / Ts])
    solver = _solver(n)
    t1, c1 = time.perf_counter(), time.process_time()
    rows = solver.size_out("g")[0] // n
    lbg = np.tile(np.concatenate([np.zeros(3), -np.ones(rows - 3)]), n)
    ubg = np.tile(np.concatenate([np.zeros(3), np.ones(rows - 3)]), n)
    # smoothing: the jumps of the leg jerk's main term l' sdddot between intervals, over j_max
    rw = np.sqrt(SMOOTHING / n) * np.max(np.abs(dl[1:-1]) / j_max, axis=1)
    pv = np.concatenate([par.T.ravel(), Ts / np.sum(Ts), us, rw])
    sol = solver(x0=np.clip(w0, lbx, ubx), p=pv, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    stats = solver.stats()
    t2, c2 = time.perf_counter(), time.process_time()
    info = {
        "status": stats.get("return_status", "?"),
        "iterations": int(stats.get("iter_count", -1)),
        "solve_time_s": t2 - t1,
        "solve_cpu_s": c2 - c1,
        "build_time_s": t1 - t0,
    }
    if not stats.get("success", False):
        raise TimingError(
            f"the jerk stage's NLP did not converge (IPOPT: {info['status']} after "
            f"{info['iterations']} iterations)"
        )
    wv = np.asarray(sol["x"]).ravel()
    xv = wv[: n + 1] * xs
    av = wv[n + 1 : 2 * n + 2] * As
    Tv = wv[3 * n + 2 :] * Ts
    xv[0] = xv[-1] = av[0] = av[-1] = 0.0
    ts = np.concatenate([[0.0], np.cumsum(Tv)])
    return JerkLaw(ts=ts, s=np.asarray(nodes, float), sd=np.maximum(xv, 0.0), sdd=av), info


# --- the stage: NLP, verification, profile ----------------------------------------------------


def _one_sided_derivatives(robot: Robot, path: PlannedPath, nodes: np.ndarray):
    """l', l'' at the nodes and l''' just after and just before each (N + 1, 9), mm."""
    _, dl, ddl, _ = leg_derivatives3(robot, path, nodes)
    right = leg_derivatives3(robot, path, np.minimum(nodes + SIDE_EPS, 1.0))[3]
    left = leg_derivatives3(robot, path, np.maximum(nodes - SIDE_EPS, 0.0))[3]
    return dl, ddl, right, left


def jerk_limited_profile(
    problem: Problem,
    path: PlannedPath,
    base: Profile,
    grid: np.ndarray,
    sd: np.ndarray,
    v_max: np.ndarray,
    a_max: np.ndarray,
    j_max: np.ndarray,
    s_cap: float,
    intervals: int | None = None,
) -> Profile:
    """The jerk-limited profile of a path, seeded from its verified TOPP-RA profile.

    Parameters
    ----------
    problem : Problem
        Supplies the robot and ``timing.rate_hz``.
    path : PlannedPath
        The certified path TOPP-RA timed; it must have a third derivative in u.
    base : Profile
        TOPP-RA's verified profile (its duration becomes ``duration_jerk_free_s``).
    grid, sd : np.ndarray
        TOPP-RA's grid along s and ds/dt there (1/s): the seed.
    v_max, a_max, j_max : np.ndarray, shape (9,)
        mm/s, mm/s^2, mm/s^3.
    s_cap : float
        The cap on ds/dt TOPP-RA used (1/s).
    intervals : int, optional
        NLP grid intervals (default :func:`jerk_intervals`).

    Returns
    -------
    Profile
        With ``jerks`` (K, 9) mm/s^3, ``duration_jerk_free_s``, ``max_jerk_ratio`` and
        ``jerk_time_s`` set.

    Raises
    ------
    TimingError
        The path has no third derivative, the NLP failed, or the profile failed its
        verification.
    """
    from dataclasses import replace

    from hybrid_opt.timing._profile import (
        DENSE_CHUNK,
        LIMIT_RTOL,
        MAX_ROWS,
        STRETCH_SAFETY,
        check_on_path,
    )

    robot = problem.robot
    t0, c0 = time.perf_counter(), time.process_time()
    n = intervals or jerk_intervals(len(path.u))
    nodes = np.linspace(0.0, 1.0, n + 1)
    dl, ddl, right, left = _one_sided_derivatives(robot, path, nodes)
    if not all(np.all(np.isfinite(x)) for x in (dl, ddl, right, left)):
        raise TimingError(f"the {path.method} path's third derivative is not finite")
    tau = S_TIME_CONSTANT * max(base.duration_lower_bound_s, 1e-9)
    s_limits = (s_cap, s_cap / tau, s_cap / tau**2)
    seed = _seed(
        np.asarray(grid, float),
        np.asarray(sd, float),
        nodes,
        s_cap,
        (dl, ddl, right),
        (v_max, a_max, j_max, s_limits[1], s_limits[2]),
    )
    law, info = solve_jerk_law(dl, ddl, right, left, v_max, a_max, j_max, s_limits, seed, nodes)
    duration = law.duration
    rate_hz = problem.timing.rate_hz
    if not np.isfinite(duration) or duration <= 0 or duration * rate_hz > MAX_ROWS:
        raise TimingError(
            f"the jerk stage gave a duration of {duration:.4g} s for the {path.method} path"
        )

    def sample(times: np.ndarray, k: float):
        s, s1, s2, s3 = law(times / k)
        s1, s2, s3 = s1 / k, s2 / k**2, s3 / k**3
        legs, l1, l2, l3 = leg_derivatives3(robot, path, s)
        v = l1 * s1[:, None]
        a = l2 * (s1**2)[:, None] + l1 * s2[:, None]
        j = l3 * (s1**3)[:, None] + 3 * l2 * (s1 * s2)[:, None] + l1 * s3[:, None]
        return s, legs, v, a, j

    def ratios(v, a, j):
        return (
            float(np.max(np.abs(v) / v_max)),
            float(np.max(np.abs(a) / a_max)),
            float(np.max(np.abs(j) / j_max)),
        )

    def dense_unstretched():
        out = np.zeros(3)
        for c in range(0, len(taus), DENSE_CHUNK):
            out = np.maximum(out, ratios(*sample(taus[c : c + DENSE_CHUNK], 1.0)[2:]))
        return out

    # the dense grid of the law's own time: 20x the control rate, every knot and the instant
    # just before it (the jerk jumps at knots)
    n_dense = int(np.ceil(duration * rate_hz * 20)) + 2
    eps = 1e-9 * duration
    taus = np.unique(
        np.clip(
            np.concatenate([np.linspace(0.0, duration, n_dense), law.ts, law.ts - eps]),
            0.0,
            duration,
        )
    )
    # monotone in s: ds/dt >= 0 everywhere (up to rounding)
    _, sdot, _, _ = law(taus)
    if np.min(sdot) < -1e-9 * max(1.0, float(np.max(sdot))):
        raise TimingError(f"the jerk-limited law runs backwards along the {path.method} path")
    # a uniform stretch k divides speed, acceleration and jerk by k, k^2 and k^3 exactly, so
    # the dense grid is evaluated once
    dense0 = dense_unstretched()
    vr, ar, jr = dense0

    def dense(k: float):
        return dense0 / np.array([k, k**2, k**3])

    need = max(vr, np.sqrt(ar), np.cbrt(jr))
    stretch = need * (1.0 + STRETCH_SAFETY) if need > 1.0 else 1.0
    period = 1.0 / rate_hz
    for _ in range(5):
        total = duration * stretch
        times = np.arange(0.0, total, period)
        if total - times[-1] > 1e-12:
            times = np.append(times, total)
        s, legs, v, a, j = sample(times, stretch)
        vr, ar, jr = np.maximum(ratios(v, a, j), dense(stretch))
        need = max(vr, np.sqrt(ar), np.cbrt(jr))
        if need <= 1.0 + LIMIT_RTOL:
            break
        stretch *= need * (1.0 + STRETCH_SAFETY)
    if max(vr, ar, jr) > 1.0 + LIMIT_RTOL:
        raise TimingError(
            f"the jerk-limited {path.method} profile breaks the limits (speed {vr:.6f}, "
            f"acceleration {ar:.6f}, jerk {jr:.6f} of the limit)"
        )
    leg_err, pos_err, ang_err = check_on_path(robot, path, s, legs, LEG_TOL, "jerk-limited ")
    return replace(
        base,
        t=times,
        u=s,
        legs=legs,
        speeds=v,
        accels=a,
        jerks=j,
        duration_s=total,
        duration_jerk_free_s=base.duration_s,
        time_stretch=stretch,
        max_speed_ratio=vr,
        max_accel_ratio=ar,
        max_jerk_ratio=jr,
        max_leg_error=leg_err,
        replay_position_error=pos_err,
        replay_angle_error=ang_err,
        jerk_time_s=time.perf_counter() - t0,
        jerk_info={**info, "intervals": n, "stage_cpu_s": time.process_time() - c0},
    )


#: the profile's legs must equal the model's legs at the path's poses within this, mm (the
#: replay's tolerance is timing.REPLAY_TOL, shared)
LEG_TOL = 1e-6
