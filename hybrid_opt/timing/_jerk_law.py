"""The jerk-limited time law and its NLP (CasADi, IPOPT) on a fixed grid of s.

Units: s for times, 1/s, 1/s^2 and 1/s^3 for the derivatives of s, mm/s, mm/s^2 and mm/s^3
for the legs' speeds, accelerations and jerks.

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
spline have a piecewise-constant third derivative). With force limits, each leg's dynamic
force ``A sddot + B sdot^2 + C`` (N, :mod:`hybrid_opt.timing._forces`) is bounded by its cap
at every node, its dynamic part ``A sddot + B sdot^2`` within the room ``cap - C`` (up) and
``cap + C`` (down) the static force leaves. The limits (the forces' room) are tightened by
:data:`NLP_MARGIN`; the speed limit of s itself (TOPP-RA's cap on ds/dt) stays. The
objective is the sum of the durations plus a small smoothing term (:data:`SMOOTHING`); the
seed is TOPP-RA's law made feasible (:mod:`hybrid_opt.timing._jerk_seed`).

The law through the NLP's nodes is :class:`JerkLaw`, C2: a quintic Hermite polynomial in
time on every interval (``s``, ``sdot`` and ``sddot`` continuous, exact rest at both ends).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from hybrid_opt.errors import TimingError

__all__ = ["IPOPT_OPTIONS", "NLP_MARGIN", "SMOOTHING", "JerkLaw", "solve_jerk_law"]

#: the NLP's limits are this fraction below the true ones, so that the law between its
#: nodes stays within them (the final uniform stretch absorbs any overshoot left)
NLP_MARGIN = 0.01
#: weight of the smoothing term of the objective, the mean square of the jumps of the leg
#: jerk (l' sdddot over j_max) between intervals, against the duration (relative to the
#: seed's); without it the jerk chatters between intervals where no limit binds (a
#: time-optimal law is not unique there)
SMOOTHING = 1e-2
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


#: per-interval parameters of the mapped constraint function: scales (6), h, 1 / (the s
#: coordinate's acceleration and jerk limits) (2), then the nine legs' coefficients, each
#: divided by its tightened limit: l' and l'' over a_max at the first node; l', l'' and l'''
#: (after the node) at the first node and l', l'' and l''' (before the node) at the second,
#: over j_max
_N_PAR = 9 + 8 * 9
#: with force limits, then the nine legs' force rows at the first node: A and B over the
#: tightened cap, C over the cap (the row ``A sddot + B sdot^2 + C`` over the cap, with its
#: dynamic part tightened, see solve_jerk_law)
_N_FORCE_PAR = 3 * 9
_SOLVERS: dict = {}


def _interval_function(forces: bool = False) -> ca.Function:
    """The constraints of one interval, in the NLP's scaled variables: the exact integration
    (3 equalities), the nine legs' acceleration at its first node and jerk at both its ends,
    the s coordinate's own acceleration and jerk (2) and, with ``forces``, the nine legs'
    forces at its first node, each normalised to [-1, 1]."""
    X0, A0, X1, A1, U, T = (ca.SX.sym(n) for n in ("x0", "a0", "x1", "a1", "u", "T"))
    p = ca.SX.sym("p", _N_PAR + (_N_FORCE_PAR if forces else 0))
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
    if forces:
        fa, fb, fc = (p[_N_PAR + 9 * k : _N_PAR + 9 + 9 * k] for k in range(3))
        out = ca.vertcat(out, fa * a0 + fb * x0**2 + fc)
    return ca.Function("jerk_interval", [X0, A0, X1, A1, U, T, p], [out])


def _solver(n: int, forces: bool = False):
    """The NLP for ``n`` intervals, with or without the force rows, built once per size (the
    path enters as parameters)."""
    key = (n, forces)
    if key in _SOLVERS:
        return _SOLVERS[key]
    f = _interval_function(forces).map(n, "serial")
    X, A = ca.MX.sym("x", n + 1), ca.MX.sym("a", n + 1)
    U, T = ca.MX.sym("u", n), ca.MX.sym("T", n)
    P = ca.MX.sym("p", _N_PAR + (_N_FORCE_PAR if forces else 0), n)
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
    _SOLVERS[key] = ca.nlpsol("jerk", "ipopt", nlp, {**IPOPT_OPTIONS, "expand": True})
    return _SOLVERS[key]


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
    forces: tuple[np.ndarray, ...] | None = None,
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
        The limits are tightened by this fraction (the forces: the room the static force
        leaves under the cap).
    forces : (A, B, C, caps), optional
        The legs' force rows ``A sddot + B sdot^2 + C`` at the nodes (each (N + 1, 9): N s^2,
        N s^2, N) and their caps (9,), N, bounded at every node; without them the NLP has no
        force rows.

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
    if forces is not None:
        fa, fb, fc, caps = forces
        # the row (A sddot + B sdot^2) / (lim cap) + C / cap within [-1, 1]: the dynamic
        # part within lim (cap - C) up and lim (cap + C) down
        blocks += [fa[:-1] / (lim * caps), fb[:-1] / (lim * caps), fc[:-1] / caps]
        par = np.vstack([par, np.empty((_N_FORCE_PAR, n))])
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
    solver = _solver(n, forces is not None)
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
