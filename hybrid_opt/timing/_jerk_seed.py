"""The jerk NLP's initial point (sdot 1/s, sddot 1/s^2, sdddot 1/s^3, durations s).

TOPP-RA's law smoothed, projected onto the NLP's exact integration (rest start and stop
included, :func:`_project_seed`) and slowed until it is feasible (:func:`_seed`).
"""

from __future__ import annotations

import warnings

import numpy as np

from hybrid_opt.timing._jerk_law import NLP_MARGIN, _scales

__all__ = ["SEED_PROJECTION_STEPS", "SEED_PROJECTION_TOL", "SEED_RAMP", "SEED_SMOOTHING"]

#: the seed's start and stop are this fraction of the fastest of s itself (see _seed)
SEED_RAMP = 0.25
#: the seed's b = sdot^2 is smoothed over this many nodes on each side (see _seed)
SEED_SMOOTHING = 4
#: Gauss-Newton steps (at most) and the largest scaled residual left when the seed is
#: projected onto the NLP's integration equalities (see _project_seed)
SEED_PROJECTION_STEPS = 20
SEED_PROJECTION_TOL = 1e-10


def _seed(
    grid, sd, nodes, s_cap, coeffs=None, limits=None, width: int = SEED_SMOOTHING, forces=None
):
    """The NLP's initial point from TOPP-RA's law (its grid and sdot there): b = sdot^2
    smoothed over ``width`` nodes on each side, projected onto the NLP's exact integration
    (:func:`_project_seed`; with trapezoidal durations a start from rest is far off it),
    then slowed down uniformly (sdot / k, sddot / k^2, sdddot / k^3, durations x k, which
    keeps the integration exact) until every constraint of the NLP holds at the nodes with
    room to spare, so that IPOPT starts inside the feasible set.

    ``coeffs`` = (l', l'', l''' after each node), each (N + 1, 9) mm, and ``limits`` =
    (v_max, a_max, j_max, s acceleration, s jerk) give the constraints; without them the
    smoothed and projected law is returned as it is. ``forces`` = (A, B, C, caps), the legs'
    force rows at the nodes (each (N + 1, 9), N s^2, N s^2, N) and their caps (9,), N, adds
    the force rows: the slow down scales their dynamic part ``A sddot + B sdot^2`` by
    ``1 / k^2``.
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
        fr = 0.0 if forces is None else _force_need(x, a, *forces)
        k = max(vr, np.sqrt(ar), np.cbrt(jr), np.sqrt(fr), 1.0) / (1.0 - 2 * NLP_MARGIN)
        x, a, u, T = x / k, a / k**2, u / k**3, T * k
    return x, a, u, T


def _force_need(x, a, fa, fb, fc, caps) -> float:
    """The largest share of its room (``cap - C`` up, ``cap + C`` down) the dynamic part of
    a leg's force ``A sddot + B sdot^2`` takes at the nodes (inf with no room left)."""
    d = fa * a[:, None] + fb * (x**2)[:, None]
    room = np.where(d > 0, caps - fc, caps + fc)
    with np.errstate(divide="ignore", invalid="ignore"):
        share = np.where(d != 0, np.abs(d) / room, 0.0)
    return float(np.max(np.where(room > 0, share, np.where(d != 0, np.inf, 0.0))))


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
