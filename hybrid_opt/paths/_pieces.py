"""Pieces of a planned path: functions of u in [0, 1] (the offset in mm, Delta) that enclose
their value and u-derivative rigorously over intervals of u, and the septic blend's
enclosure.

A piece is an object with ``enclose(a, b) -> (value, derivative)``, two
:class:`~hybrid_opt.kinematics.Interval` of shape (M, k) that contain, for every u in
``[a_i, b_i]``, the value and the u-derivative of the piece. The pieces cover the planners'
forms:

- :class:`ConstantPiece`: zero or a constant (the nominal path);
- :meth:`PPolyPiece.linear`: piecewise linear between samples (the greedy planner's
  ``np.interp``);
- :meth:`PPolyPiece.from_ppoly`: any scipy ``PPoly``, e.g. a ``CubicSpline`` (the greedy
  path's C2 interpolation for timing): its float coefficients *are* the function;
- :meth:`PPolyPiece.from_bspline` / :meth:`PPolyPiece.from_control_points`: any scipy
  ``BSpline`` (the optimal planner's clamped uniform cubic ``B(u) @ c``), converted to
  piecewise polynomial form in exact rational arithmetic
  (:mod:`hybrid_opt.paths._exact_bspline`) and rounded outward once, so the conversion adds
  no unaccounted error;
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
arithmetic. Every constant that is not a float of the input (the slopes of the linear
pieces, the B-spline's polynomial coefficients) is an interval that contains the exact
value.
"""

from __future__ import annotations

import numpy as np

from hybrid_opt.errors import InputError
from hybrid_opt.kinematics import Interval, hull
from hybrid_opt.paths._exact_bspline import BSplineControl, _piece_bases, clamped_uniform_knots

__all__ = [
    "BumpPiece",
    "ConstantPiece",
    "PPolyPiece",
    "Piece",
    "ProductPiece",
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

    Attributes
    ----------
    control : BSplineControl or None
        The knots and control points of a piece built from a B-spline
        (:meth:`from_bspline`, :meth:`from_control_points`); None for the others.
    """

    control: BSplineControl | None = None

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
        out = cls(breaks, Interval(total.lo.transpose(1, 0, 2), total.hi.transpose(1, 0, 2)))
        knots, points = t.copy(), c[:n].copy()
        knots.setflags(write=False)
        points.setflags(write=False)
        out.control = BSplineControl(knots, points, k)
        return out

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
