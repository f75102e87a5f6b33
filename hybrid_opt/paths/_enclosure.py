"""Rigorous enclosures of a planned path and of its u-derivative over intervals of u.

Every path of the planners has the form

    pose(u)  = P0 + (P1 - P0) s(u) + [offset(u), 0, 0, 0],   s(u) = 35u^4 - 84u^5 + 70u^6 - 20u^7
    delta(u) = Delta(u)                                        (1 column, or 3: z, alpha, beta)

with ``q(u) = [pose(u), delta(u)]`` in (mm, rad, 1) and u in [0, 1]. The offset and Delta are
*pieces*: objects with ``enclose(a, b) -> (value, derivative)``, two :class:`~hybrid_opt.
intervals.Interval` of shape (M, k) that contain, for every u in ``[a_i, b_i]``, the value and
the u-derivative of the piece. The pieces cover the planners' forms:

- :class:`ConstantPiece`: zero or a constant (the nominal path);
- :meth:`PPolyPiece.linear`: piecewise linear between samples (the greedy planner's
  ``np.interp``);
- :meth:`PPolyPiece.from_ppoly`: any scipy ``PPoly``, e.g. a ``CubicSpline`` (the greedy
  path's C2 interpolation for timing): its float coefficients *are* the function;
- :meth:`PPolyPiece.from_bspline` / :meth:`PPolyPiece.from_control_points`: any scipy
  ``BSpline`` (the optimal planner's clamped uniform cubic ``B(u) @ c``), converted to
  piecewise polynomial form in exact rational arithmetic and rounded outward once, so the
  conversion adds no unaccounted error;
- :class:`BumpPiece`: ``256 u^4 (1 - u)^4`` times another piece (the optimal planner's
  offset ``phi(u) B(u) @ C``).

A piecewise polynomial is enclosed by interval Horner evaluation on each polynomial piece
that ``[a, b]`` meets (``[a, b]`` is split at the breakpoints and the parts' enclosures are
joined; the derivative enclosure is the hull of every piece's, one-sided at a kink): each
polynomial ``p_i`` whose closed interval ``[x_i, x_{i+1}]`` meets ``[a, b]`` in a part of
positive length is enclosed on that part, ends included (for ``a == b`` on a breakpoint,
the piece starting there, as scipy evaluates it). For a continuous piecewise polynomial (the
exact B-spline conversion, the linear interpolant) that is the function. Float ``PPoly``
coefficients may not join exactly (a jump of a few ulps at a breakpoint);
:func:`hybrid_opt.certify._path_proof.prove_path` therefore cuts its intervals at every piece's
:attr:`Piece.breakpoints`: each of its intervals lies in one closed piece, where the path is
one smooth polynomial (as the mean-value form needs), and a breakpoint is covered by both
pieces' closed intervals, so also by the one scipy uses there.

The septic blend is enclosed through its monotonicity (``s' = 140 (u (1 - u))^3 >= 0`` on
[0, 1]): ``s([a, b]) = [s(a), s(b)]``, with ``s(a)``, ``s(b)`` evaluated in interval
arithmetic. Every constant that is not a float of the input (``P1 - P0``, the slopes of the
linear pieces, the B-spline's polynomial coefficients) is an interval that contains the exact
value.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from hybrid_opt.errors import InputError
from hybrid_opt.kinematics import Interval, hull

__all__ = [
    "BumpPiece",
    "ConstantPiece",
    "PPolyPiece",
    "PathBox",
    "PathEnclosure",
    "Piece",
    "ProductPiece",
    "clamped_uniform_knots",
    "polynomial_piece",
    "septic_enclosure",
]


def _check_u(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    a = np.atleast_1d(np.asarray(a, dtype=float))
    b = np.atleast_1d(np.asarray(b, dtype=float))
    if a.shape != b.shape or a.ndim != 1:
        raise InputError(f"a and b must be arrays of one shape (M,), got {a.shape}, {b.shape}")
    if not (np.all(a <= b) and np.all(a >= 0.0) and np.all(b <= 1.0)):
        raise InputError("intervals of u must satisfy 0 <= a <= b <= 1")
    return a, b


def _u_interval(a: np.ndarray, b: np.ndarray) -> Interval:
    return Interval(a, b)


def _w_enclosure(a: np.ndarray, b: np.ndarray) -> Interval:
    """``w(u) = u (1 - u)`` over [a, b] in [0, 1], tight: w rises to 1/4 at u = 1/2, then
    falls, so its range is the hull of its values at a and b and, if 1/2 is inside, 1/4."""
    wa = Interval.point(a) * (1.0 - Interval.point(a))
    wb = Interval.point(b) * (1.0 - Interval.point(b))
    w = hull(wa, wb)
    top = (a <= 0.5) & (b >= 0.5)
    return Interval(np.maximum(w.lo, 0.0), np.where(top, np.maximum(w.hi, 0.25), w.hi))


def septic_enclosure(a, b) -> tuple[Interval, Interval]:
    """The septic blend ``s(u)`` and ``s'(u)`` over intervals [a, b] of [0, 1].

    Parameters
    ----------
    a, b : array_like, shape (M,)
        Interval ends, ``0 <= a <= b <= 1``.

    Returns
    -------
    s, ds : Interval, shape (M,)
        Contain ``s(u)`` and ``s'(u) = 140 (u (1 - u))^3`` for every u in ``[a_i, b_i]``.
    """
    a, b = _check_u(a, b)

    def s_point(x):
        u = Interval.point(x)
        poly = 35.0 - 84.0 * u + 70.0 * (u * u) - 20.0 * (u * u) * u
        return (u * u).square() * poly

    sa, sb = s_point(a), s_point(b)
    s = Interval(np.maximum(sa.lo, 0.0), np.minimum(sb.hi, 1.0))  # s is within [0, 1]
    w = _w_enclosure(a, b)
    ds = 140.0 * (w * w.square())
    return s, ds


class Piece:
    """A function of u in [0, 1] with ``k`` columns that can be enclosed over intervals.

    Subclasses implement :meth:`enclose`.

    Attributes
    ----------
    columns : int
        Number of columns ``k`` (3 for an offset; 1 or 3 for Delta).
    """

    columns: int

    @property
    def breakpoints(self) -> np.ndarray:
        """Values of u where the piece changes polynomial (interior breakpoints), shape (n,).

        Within a closed interval between two consecutive breakpoints the piece is one
        polynomial (smooth), which is what the mean-value bounds of :mod:`hybrid_opt.certify`
        need; the proof cuts its intervals there.
        """
        return np.zeros(0)

    def enclose(self, a, b) -> tuple[Interval, Interval]:
        """Enclosures of the value and the u-derivative over each ``[a_i, b_i]``.

        Parameters
        ----------
        a, b : array_like, shape (M,)
            ``0 <= a <= b <= 1``.

        Returns
        -------
        value, derivative : Interval, shape (M, k)
        """
        raise NotImplementedError


class ConstantPiece(Piece):
    """A constant function (zero derivative).

    Parameters
    ----------
    values : array_like, shape (k,)
        The constant (mm for an offset, 1 for Delta).
    """

    def __init__(self, values):
        v = np.atleast_1d(np.asarray(values, dtype=float))
        if v.ndim != 1 or not np.all(np.isfinite(v)):
            raise InputError("a constant piece needs finite values of shape (k,)")
        self.values = v
        self.columns = len(v)

    def enclose(self, a, b) -> tuple[Interval, Interval]:
        a, b = _check_u(a, b)
        shape = (len(a), self.columns)
        val = Interval.point(np.broadcast_to(self.values, shape).copy())
        zero = np.zeros(shape)
        return val, Interval.point(zero)


def _fraction_interval(values) -> tuple[np.ndarray, np.ndarray]:
    """Outward float bounds of exact rationals (``float(Fraction)`` rounds to nearest)."""
    flat = list(np.ravel(np.asarray(values, dtype=object)))
    lo = np.empty(len(flat))
    hi = np.empty(len(flat))
    for i, fr in enumerate(flat):
        f = float(fr)
        lo[i] = f if Fraction(f) <= fr else np.nextafter(f, -np.inf)
        hi[i] = f if Fraction(f) >= fr else np.nextafter(f, np.inf)
    shape = np.shape(values)
    return lo.reshape(shape), hi.reshape(shape)


def _poly_mul(p: list, q: list) -> list:
    out = [Fraction(0)] * (len(p) + len(q) - 1)
    for i, x in enumerate(p):
        if x:
            for j, y in enumerate(q):
                out[i + j] += x * y
    return out


def _poly_add(p: list, q: list) -> list:
    n = max(len(p), len(q))
    p = p + [Fraction(0)] * (n - len(p))
    q = q + [Fraction(0)] * (n - len(q))
    return [x + y for x, y in zip(p, q, strict=True)]


@functools.lru_cache(maxsize=64)
def _piece_bases(t: tuple, k: int, n: int) -> tuple[np.ndarray, np.ndarray, Interval]:
    """The non-empty pieces ``[t_i, t_{i+1})`` of a degree-k B-spline with n control points
    and knots ``t``: each piece's first control point index ``i - k`` (P,), the breaks
    (P + 1,) and the coefficients of its k + 1 basis polynomials in ``y = x - t_i`` (highest
    power first) as outward-rounded intervals, shape (P, k + 1 powers, k + 1 functions)."""
    tf = [Fraction(x) for x in t]
    first, breaks, coef = [], [], []
    for i in range(k, n):
        if tf[i + 1] == tf[i]:
            continue
        local = _bspline_local_basis(tf, k, i)
        coef.append([[_at(poly, p) for poly in local] for p in range(k, -1, -1)])
        first.append(i - k)
        breaks.append(t[i])
    breaks.append(t[n])
    lo, hi = _fraction_interval(np.array(coef, dtype=object))
    out = np.array(first), np.array(breaks), lo, hi
    for arr in out:
        arr.setflags(write=False)  # shared by every spline of these knots
    return out[0], out[1], Interval(lo, hi)


def _at(poly: list, p: int) -> Fraction:
    return poly[p] if p < len(poly) else Fraction(0)


def _bspline_local_basis(t: list, k: int, i: int) -> list:
    """The k+1 B-splines ``B_{j,k}``, j = i-k..i, that are non-zero on ``[t_i, t_{i+1})``,
    as exact polynomials in ``y = x - t_i`` (coefficient lists, ascending powers)."""
    ti = t[i]
    basis = {i: [Fraction(1)]}  # degree 0
    for d in range(1, k + 1):
        new = {}
        for j in range(i - d, i + 1):
            total = [Fraction(0)]
            left = basis.get(j)
            if left is not None and t[j + d] != t[j]:
                fac = [(ti - t[j]) / (t[j + d] - t[j]), 1 / (t[j + d] - t[j])]
                total = _poly_add(total, _poly_mul(fac, left))
            right = basis.get(j + 1)
            if right is not None and t[j + d + 1] != t[j + 1]:
                den = t[j + d + 1] - t[j + 1]
                fac = [(t[j + d + 1] - ti) / den, -1 / den]
                total = _poly_add(total, _poly_mul(fac, right))
            new[j] = total
        basis = new
    return [basis[j] for j in range(i - k, i + 1)]


def clamped_uniform_knots(n_ctrl: int, degree: int = 3) -> np.ndarray:
    """Clamped uniform knots on [0, 1] for ``n_ctrl`` control points, the optimal planner's
    (``degree`` zeros, ``linspace(0, 1, n_ctrl - degree + 1)``, ``degree`` ones)."""
    if n_ctrl < degree + 1:
        raise InputError(f"a degree-{degree} B-spline needs >= {degree + 1} control points")
    inner = np.linspace(0.0, 1.0, n_ctrl - degree + 1)
    return np.concatenate([np.zeros(degree), inner, np.ones(degree)])


class PPolyPiece(Piece):
    """A piecewise polynomial with interval coefficients, scipy ``PPoly``'s convention.

    On ``[x_i, x_{i+1}]`` the function is ``sum_m c[m, i] (u - x_i)^(K - m)`` (K the degree),
    with every true coefficient inside the interval ``coeffs[m, i, :]``.

    Parameters
    ----------
    breaks : array_like, shape (n + 1,)
        Increasing breakpoints; the domain ``[x_0, x_n]`` must contain every u asked for.
    coeffs : Interval, shape (K + 1, n, k)
        Coefficient enclosures.
    """

    def __init__(self, breaks, coeffs: Interval):
        x = np.asarray(breaks, dtype=float)
        if x.ndim != 1 or len(x) < 2 or not np.all(np.diff(x) > 0):
            raise InputError("breakpoints must be increasing, shape (n + 1,)")
        if coeffs.lo.ndim != 3 or coeffs.lo.shape[1] != len(x) - 1:
            raise InputError(f"coefficients must have shape (K + 1, {len(x) - 1}, k)")
        self.breaks = x
        self.coeffs = Interval(np.array(coeffs.lo), np.array(coeffs.hi))
        self.columns = coeffs.lo.shape[2]
        order = coeffs.lo.shape[0]
        # derivative coefficients (K - m) c[m]: exact small integers times intervals
        if order > 1:
            dlo, dhi = [], []
            for m in range(order - 1):
                d = self.coeffs[m] * float(order - 1 - m)
                dlo.append(d.lo)
                dhi.append(d.hi)
            self._dcoeffs = Interval(np.array(dlo), np.array(dhi))
        else:
            z = np.zeros((1, *coeffs.lo.shape[1:]))
            self._dcoeffs = Interval(z, z)

    @property
    def breakpoints(self) -> np.ndarray:
        """The interior breakpoints ``x_1 .. x_{n-1}``."""
        return self.breaks[1:-1].copy()

    # --- construction ---------------------------------------------------------------------

    @classmethod
    def from_ppoly(cls, pp) -> PPolyPiece:
        """A scipy ``PPoly`` (``CubicSpline`` is one) with coefficients ``pp.c`` of shape
        (K + 1, n) or (K + 1, n, k): the float coefficients are the function, exactly.

        Float coefficients need not join exactly at a breakpoint (a jump of a few ulps); each
        closed piece is enclosed with its own polynomial, and the proofs cut their intervals
        at :attr:`breakpoints`, so every u is covered whichever piece owns a breakpoint."""
        c = np.asarray(pp.c, dtype=float)
        if c.ndim == 2:
            c = c[:, :, None]
        return cls(pp.x, Interval.point(c))

    @classmethod
    def linear(cls, u, values) -> PPolyPiece:
        """The piecewise linear interpolant of ``values`` at ``u`` (``np.interp``'s function).

        Parameters
        ----------
        u : array_like, shape (n,)
            Increasing samples covering the u asked for (e.g. ``linspace(0, 1, n)``).
        values : array_like, shape (n,) or (n, k)
        """
        u = np.asarray(u, dtype=float)
        v = np.asarray(values, dtype=float)
        if v.ndim == 1:
            v = v[:, None]
        if v.shape[0] != len(u):
            raise InputError("values must have one row per sample of u")
        du = Interval.point(u[1:]) - Interval.point(u[:-1])
        dv = Interval.point(v[1:]) - Interval.point(v[:-1])
        slope = dv * du.reciprocal().expand()
        v0 = v[:-1]
        return cls(u, Interval(np.stack([slope.lo, v0]), np.stack([slope.hi, v0])))

    @classmethod
    def from_bspline(cls, spl) -> PPolyPiece:
        """A scipy ``BSpline`` (knots ``t``, coefficients ``c`` (n,) or (n, k), degree ``k``)
        on its base interval ``[t_k, t_n]``, converted to polynomial pieces: the pieces'
        basis polynomials in exact rational arithmetic (the knots are exact rationals),
        rounded outward, and combined with the control points in interval arithmetic."""
        return cls._from_knots(spl.t, spl.c, spl.k)

    @classmethod
    def _from_knots(cls, t, c, k) -> PPolyPiece:
        """:meth:`from_bspline` of knots ``t``, coefficients ``c`` and degree ``k``."""
        t = np.asarray(t, dtype=float)
        c = np.asarray(c, dtype=float)
        if c.ndim == 1:
            c = c[:, None]
        k = int(k)
        n = c.shape[0]
        if len(t) < n + k + 1:
            raise InputError("BSpline needs len(t) >= len(c) + k + 1")
        first, breaks, basis = _piece_bases(tuple(t.tolist()), k, n)
        # control points of each piece: (P, k + 1, columns), j = i - k .. i
        ctrl = c[first[:, None] + np.arange(k + 1)[None, :]]
        total = None
        for j in range(k + 1):  # sum over the basis functions, rounded outward
            term = basis[:, :, j, None] * ctrl[:, None, j, :]  # (P, powers, columns)
            total = term if total is None else total + term
        # PPoly layout: (powers, pieces, columns)
        return cls(breaks, Interval(total.lo.transpose(1, 0, 2), total.hi.transpose(1, 0, 2)))

    @classmethod
    def from_control_points(cls, c, degree: int = 3) -> PPolyPiece:
        """``B(u) @ c``: a clamped uniform B-spline on [0, 1] (the optimal planner's
        ``SplineFunction``), control points ``c`` of shape (n_ctrl,) or (n_ctrl, k)."""
        c = np.asarray(c, dtype=float)
        return cls._from_knots(clamped_uniform_knots(c.shape[0], degree), c, degree)

    # --- enclosure ------------------------------------------------------------------------

    def _horner(self, coeffs: Interval, piece: np.ndarray, y: Interval) -> Interval:
        c = coeffs[:, piece, :]  # (K + 1, M, k)
        out = c[0]
        for m in range(1, c.shape[0]):
            out = out * y + c[m]
        return out

    def enclose(self, a, b) -> tuple[Interval, Interval]:
        a, b = _check_u(a, b)
        x = self.breaks
        if np.any(a < x[0]) or np.any(b > x[-1]):
            raise InputError(f"u outside the piecewise polynomial's domain [{x[0]}, {x[-1]}]")
        n = len(x) - 1
        ia = np.clip(np.searchsorted(x, a, side="right") - 1, 0, n - 1)
        ib = np.clip(np.searchsorted(x, b, side="left") - 1, 0, n - 1)
        ib = np.maximum(ib, ia)
        val = der = None
        for s in range(int(np.max(ib - ia)) + 1):
            p = np.minimum(ia + s, ib)
            lo_u = np.maximum(a, x[p])
            hi_u = np.maximum(np.minimum(b, x[p + 1]), lo_u)
            # y = u - x_p >= 0 on the part; its rounded lower end may not go below 0
            y = Interval(lo_u, hi_u) - x[p]
            y = Interval(np.maximum(y.lo, 0.0), y.hi).expand()
            v = self._horner(self.coeffs, p, y)
            d = self._horner(self._dcoeffs, p, y)
            val = v if val is None else hull(val, v)
            der = d if der is None else hull(der, d)
        return val, der


class BumpPiece(Piece):
    """``phi(u) * inner(u)`` with ``phi(u) = 256 u^4 (1 - u)^4``: the optimal planner's
    offset ``phi(u) B(u) @ C`` (zero with three zero derivatives at both ends).

    Parameters
    ----------
    inner : Piece
        E.g. ``PPolyPiece.from_control_points(C)`` with C of shape (n_ctrl, 3), mm.
    """

    def __init__(self, inner: Piece):
        self.inner = inner
        self.columns = inner.columns

    @property
    def breakpoints(self) -> np.ndarray:
        return self.inner.breakpoints

    def enclose(self, a, b) -> tuple[Interval, Interval]:
        a, b = _check_u(a, b)
        w = _w_enclosure(a, b)
        w2 = w.square()
        phi = 256.0 * w2.square()
        dphi = 1024.0 * (w2 * w) * (1.0 - 2.0 * _u_interval(a, b))
        v, d = self.inner.enclose(a, b)
        val = v * phi.expand()
        der = v * dphi.expand() + d * phi.expand()
        return val, der


class ProductPiece(Piece):
    """``factor(u) * inner(u)``, the factor one column (broadcast over the inner's columns):
    a task segment's offset ``phi(u) B(u) @ C``, phi also zero at its pass-through waypoints.
    """

    def __init__(self, factor: Piece, inner: Piece):
        if factor.columns != 1:
            raise InputError("the factor of a product piece has one column")
        self.factor = factor
        self.inner = inner
        self.columns = inner.columns

    @property
    def breakpoints(self) -> np.ndarray:
        return np.union1d(self.factor.breakpoints, self.inner.breakpoints)

    def enclose(self, a, b) -> tuple[Interval, Interval]:
        f, df = self.factor.enclose(a, b)
        v, d = self.inner.enclose(a, b)
        shape = v.lo.shape
        f, df = f.broadcast_to(shape), df.broadcast_to(shape)
        return v * f, v * df + d * f


def polynomial_piece(coefficients) -> PPolyPiece:
    """A polynomial on [0, 1] from its float coefficients, lowest power first (numpy's
    ``Polynomial.coef``), one column: the float coefficients are the function, exactly."""
    c = np.asarray(coefficients, dtype=float)[::-1]
    return PPolyPiece(np.array([0.0, 1.0]), Interval.point(c[:, None, None]))


@dataclass(frozen=True)
class PathBox:
    """Enclosures of a path over M intervals of u.

    Attributes
    ----------
    q, dq : Interval, shape (M, 9)
        ``[pose, delta]`` (mm, rad, 1) and its u-derivative.
    offset, doffset : Interval, shape (M, 3)
        The position offset from the nominal path (mm) and its u-derivative.
    """

    q: Interval
    dq: Interval
    offset: Interval
    doffset: Interval


class PathEnclosure:
    """A planned path ``q(u) = [P0 + (P1 - P0) s(u) + [offset(u), 0, 0, 0], Delta(u)]``.

    Parameters
    ----------
    start, goal : array_like, shape (6,)
        ``P0``, ``P1`` (mm, rad).
    delta : Piece or float or array_like
        Delta(u) with 1 column (a scalar Delta, used for z, alpha and beta) or 3; a number or
        3 numbers make a :class:`ConstantPiece`.
    offset : Piece or None
        The position offset (3 columns, mm); None for none.
    nominal : Piece or None
        The nominal poses (6 columns) when they are not the septic from start to goal (a
        task segment through pass-through waypoints).
    """

    def __init__(self, start, goal, delta, offset: Piece | None = None, nominal=None):
        self.start = np.asarray(start, dtype=float).reshape(6)
        self.goal = np.asarray(goal, dtype=float).reshape(6)
        if not (np.all(np.isfinite(self.start)) and np.all(np.isfinite(self.goal))):
            raise InputError("start and goal must be finite")
        self.delta = delta if isinstance(delta, Piece) else ConstantPiece(delta)
        if self.delta.columns not in (1, 3):
            raise InputError("Delta must have 1 or 3 columns")
        if offset is not None and offset.columns != 3:
            raise InputError("the offset must have 3 columns (x, y, z)")
        self.offset = offset
        if nominal is not None and nominal.columns != 6:
            raise InputError("the nominal poses must have 6 columns")
        self.nominal = nominal
        self._span = Interval.point(self.goal) - Interval.point(self.start)

    @property
    def breakpoints(self) -> np.ndarray:
        """Interior breakpoints of the offset and Delta pieces, sorted, shape (n,)."""
        parts = [self.delta.breakpoints]
        if self.offset is not None:
            parts.append(self.offset.breakpoints)
        if self.nominal is not None:
            parts.append(self.nominal.breakpoints)
        return np.unique(np.concatenate(parts))

    @property
    def scalar_delta(self) -> bool:
        """True when Delta is one column (the same value for z, alpha and beta)."""
        return self.delta.columns == 1

    def enclose(self, a, b) -> PathBox:
        """Enclosures of q, dq/du and the offset over each ``[a_i, b_i]``.

        Parameters
        ----------
        a, b : array_like, shape (M,)
            ``0 <= a <= b <= 1``; ``a == b`` gives the enclosure of one point.
        """
        a, b = _check_u(a, b)
        m = len(a)
        if self.nominal is not None:
            pose, dpose = self.nominal.enclose(a, b)
        else:
            s, ds = septic_enclosure(a, b)
            pose = self._span[None, :] * s.expand() + self.start[None, :]
            dpose = self._span[None, :] * ds.expand()
        if self.offset is not None:
            off, doff = self.offset.enclose(a, b)
        else:
            z = np.zeros((m, 3))
            off, doff = Interval.point(z), Interval.point(z)
        pad = np.zeros((m, 3))
        pose = pose + Interval(np.hstack([off.lo, pad]), np.hstack([off.hi, pad]))
        dpose = dpose + Interval(np.hstack([doff.lo, pad]), np.hstack([doff.hi, pad]))
        dv, dd = self.delta.enclose(a, b)
        if dv.shape[1] == 1:
            dv = dv.broadcast_to((m, 3))
            dd = dd.broadcast_to((m, 3))
        q = Interval(np.hstack([pose.lo, dv.lo]), np.hstack([pose.hi, dv.hi]))
        dq = Interval(np.hstack([dpose.lo, dd.lo]), np.hstack([dpose.hi, dd.hi]))
        return PathBox(q=q, dq=dq, offset=off, doffset=doff)
