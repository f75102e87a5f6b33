"""Smooth functions of u in [0, 1] for the optimal planner: Delta(u) and the via offsets.

- ``Delta(u) = B(u) @ c``: a clamped uniform cubic B-spline; by the convex-hull property,
  control points within ``delta_bounds`` keep Delta within them for every u.
- ``offset(u) = phi(u) * (B(u) @ C)`` with ``phi(u) = 256 u^4 (1 - u)^4``: zero, with zero
  first, second and third derivatives, at both ends, so the path stays rest-to-rest and keeps
  its start and goal; ``0 <= phi <= 1``.

The basis is evaluated here with numpy (Cox-de Boor on the span of each u, derivatives
through the control points' differences, as scipy's ``BSpline.derivative``): importing
``scipy.interpolate`` for it cost about half a second of every start-up. At u = 1
the last span's polynomial is used (scipy's ``extrapolate=True``).
"""

from __future__ import annotations

from functools import cache

import numpy as np

from hybrid_opt.paths._exact_bspline import clamped_uniform_knots

DEGREE = 3


def knots(n_ctrl: int, degree: int = DEGREE) -> np.ndarray:
    """Clamped uniform knots on [0, 1] for ``n_ctrl`` control points (the enclosures' own,
    :func:`hybrid_opt.paths._exact_bspline.clamped_uniform_knots`: one definition for both)."""
    return clamped_uniform_knots(n_ctrl, degree)


def _local_basis(u: np.ndarray, t: np.ndarray, degree: int) -> tuple[np.ndarray, np.ndarray]:
    """The ``degree + 1`` basis functions that may be nonzero at each u (Cox-de Boor,
    Piegl and Tiller's algorithm A2.2): the span ``s`` of each u, shape (M,), and the values
    of functions ``s - degree .. s``, shape (M, degree + 1). u must lie in
    ``[t[degree], t[-degree - 1]]``; the right end belongs to the last span."""
    s = np.searchsorted(t, u, side="right") - 1
    s = np.clip(s, degree, len(t) - degree - 2)
    n = [np.ones(len(u))]
    left, right = [None], [None]  # left[j] = u - t[s + 1 - j], right[j] = t[s + j] - u
    for j in range(1, degree + 1):
        left.append(u - t[s + 1 - j])
        right.append(t[s + j] - u)
        saved = 0.0
        for r in range(j):
            temp = n[r] / (right[r + 1] + left[j - r])
            n[r] = saved + right[r + 1] * temp
            saved = left[j - r] * temp
        n.append(saved)
    return s, np.stack(n, axis=1)


def _derivative_matrix(t: np.ndarray, degree: int) -> np.ndarray:
    """The (n - 1, n) matrix taking the control points of a spline on knots ``t`` to those
    of its u-derivative, of degree ``degree - 1`` on ``t[1:-1]``."""
    n = len(t) - degree - 1
    scale = degree / (t[degree + 1 : degree + n] - t[1:n])
    d = np.zeros((n - 1, n))
    i = np.arange(n - 1)
    d[i, i] = -scale
    d[i, i + 1] = scale
    return d


@cache
def _derivative_chain(n_ctrl: int, deriv: int) -> tuple[np.ndarray, np.ndarray]:
    """Knots of the ``deriv``-th derivative's spline and the (n_ctrl - deriv, n_ctrl) matrix
    of its control points."""
    t, m = knots(n_ctrl), np.eye(n_ctrl)
    for k in range(deriv):
        m = _derivative_matrix(t, DEGREE - k) @ m
        t = t[1:-1]
    t.setflags(write=False)
    m.setflags(write=False)
    return t, m


def bspline_basis(u, n_ctrl: int, deriv: int = 0) -> np.ndarray:
    """Basis matrix (or its ``deriv``-th u-derivative), shape (len(u), n_ctrl).

    Parameters
    ----------
    u : array_like, shape (M,)
        Values in [0, 1].
    n_ctrl : int
        Number of control points (>= 4).
    deriv : int
        0..3.
    """
    if deriv not in (0, 1, 2, 3):
        raise ValueError(f"deriv must be 0..3, got {deriv}")
    u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
    t, m = _derivative_chain(n_ctrl, deriv)
    p = DEGREE - deriv
    s, vals = _local_basis(u, t, p)
    dense = np.zeros((len(u), n_ctrl - deriv))
    rows = np.arange(len(u))[:, None]
    dense[rows, s[:, None] - p + np.arange(p + 1)] = vals
    return dense @ m if deriv else dense


@cache
def bump_polynomial(zeros: tuple[float, ...]) -> np.polynomial.Polynomial:
    """``phi(u) = 256 u^4 (1 - u)^4 prod_j ((u - u_j) / s_j)^2`` as a polynomial in u, with
    ``s_j = max(u_j, 1 - u_j)`` so that each factor is at most 1 on [0, 1]: zero, with zero
    slope, at each pass-through waypoint ``u_j`` too (a task's segment)."""
    p = (
        np.polynomial.Polynomial([0.0, 0.0, 0.0, 0.0, 256.0])
        * np.polynomial.Polynomial([1.0, -1.0]) ** 4
    )
    for z in zeros:
        scale = max(z, 1.0 - z)
        p = p * np.polynomial.Polynomial([-z / scale, 1.0 / scale]) ** 2
    return p


def bump(u, deriv: int = 0, zeros: tuple[float, ...] = ()) -> np.ndarray:
    """``phi(u) = 256 u^4 (1 - u)^4`` or its first or second u-derivative, shape (M,); with
    ``zeros``, the polynomial of :func:`bump_polynomial` (also zero at each of them)."""
    u = np.asarray(u, dtype=float)
    if zeros:
        if deriv not in (0, 1, 2, 3):
            raise ValueError(f"deriv must be 0..3, got {deriv}")
        return (
            bump_polynomial(tuple(zeros)).deriv(deriv)(u)
            if deriv
            else bump_polynomial(tuple(zeros))(u)
        )
    v = u * (1 - u)
    dv = 1 - 2 * u
    if deriv == 0:
        return 256 * v**4
    if deriv == 1:
        return 1024 * v**3 * dv
    if deriv == 2:
        return 3072 * v**2 * dv**2 - 2048 * v**3
    if deriv == 3:
        return 6144 * v * dv**3 - 18432 * v**2 * dv
    raise ValueError(f"deriv must be 0..3, got {deriv}")


def offset_basis(u, n_ctrl: int, deriv: int = 0, zeros: tuple[float, ...] = ()) -> np.ndarray:
    """Basis of the offset ``phi(u) B(u)`` (or its u-derivative), shape (len(u), n_ctrl)."""
    if deriv == 0:
        return bump(u, 0, zeros)[:, None] * bspline_basis(u, n_ctrl)
    if deriv == 1:
        return bump(u, 1, zeros)[:, None] * bspline_basis(u, n_ctrl) + bump(u, 0, zeros)[
            :, None
        ] * bspline_basis(u, n_ctrl, 1)
    if deriv == 2:
        return (
            bump(u, 2, zeros)[:, None] * bspline_basis(u, n_ctrl)
            + 2 * bump(u, 1, zeros)[:, None] * bspline_basis(u, n_ctrl, 1)
            + bump(u, 0, zeros)[:, None] * bspline_basis(u, n_ctrl, 2)
        )
    raise ValueError(f"deriv must be 0..2, got {deriv}")


class SplineFunction:
    """``B(u) @ c`` for fixed control points c (n_ctrl,) or (n_ctrl, k), with three
    derivatives; fast to evaluate many times (the basis matrices are for building the
    NLP): each call evaluates only the ``DEGREE + 1 - deriv`` basis functions of each u's
    span."""

    def __init__(self, c: np.ndarray):
        c = np.asarray(c, dtype=float)
        n = c.shape[0]
        flat = c.reshape(n, -1)
        self._shape = c.shape[1:]
        # knots and control points of each derivative (scipy's BSpline.derivative)
        self._splines = []
        for deriv in range(4):
            t, m = _derivative_chain(n, deriv)
            self._splines.append((t, m @ flat if deriv else flat))

    def __call__(self, u, deriv: int = 0) -> np.ndarray:
        u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
        t, c = self._splines[deriv]
        p = DEGREE - deriv
        s, vals = _local_basis(u.ravel(), t, p)
        out = vals[:, 0, None] * c[s - p]
        for r in range(1, p + 1):
            out += vals[:, r, None] * c[s - p + r]
        return out.reshape(u.shape + self._shape)


class OffsetFunction:
    """``phi(u) B(u) @ c`` for fixed control points c (n_ctrl, 3), with two derivatives, mm;
    ``zeros``: the pass-through waypoints' u, where phi (and the offset) vanish too."""

    def __init__(self, c: np.ndarray, zeros: tuple[float, ...] = ()):
        self._b = SplineFunction(c)
        self.zeros = tuple(zeros)

    def __call__(self, u, deriv: int = 0) -> np.ndarray:
        u = np.asarray(u, dtype=float)
        z = self.zeros
        if deriv == 0:
            return bump(u, 0, z)[:, None] * self._b(u)
        if deriv == 1:
            return bump(u, 1, z)[:, None] * self._b(u) + bump(u, 0, z)[:, None] * self._b(u, 1)
        if deriv == 2:
            return (
                bump(u, 2, z)[:, None] * self._b(u)
                + 2 * bump(u, 1, z)[:, None] * self._b(u, 1)
                + bump(u, 0, z)[:, None] * self._b(u, 2)
            )
        if deriv == 3:  # the jerk stage
            return (
                bump(u, 3, z)[:, None] * self._b(u)
                + 3 * bump(u, 2, z)[:, None] * self._b(u, 1)
                + 3 * bump(u, 1, z)[:, None] * self._b(u, 2)
                + bump(u, 0, z)[:, None] * self._b(u, 3)
            )
        raise ValueError(f"deriv must be 0..3, got {deriv}")


class ClampedCubic:
    """The C2 cubic spline through ``(x_i, y_i)`` with zero slope at both ends, in piecewise
    polynomial form: scipy's ``CubicSpline(x, y, bc_type="clamped")`` without importing
    ``scipy.interpolate`` (0.3-0.9 s of CPU by the machine's speed); the same
    coefficients to rounding.

    Attributes
    ----------
    x : np.ndarray, shape (n,)
        Breakpoints (increasing).
    c : np.ndarray, shape (4, n - 1, d)
        ``c[k, i]`` multiplies ``(t - x_i)^(3 - k)`` on ``[x_i, x_{i+1}]`` (scipy's PPoly
        layout, which :meth:`hybrid_opt.paths.PPolyPiece.from_ppoly` reads).
    """

    def __init__(self, x, y):
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        if y.ndim == 1:
            y = y[:, None]
        n = len(x)
        if n < 2 or np.any(np.diff(x) <= 0):
            raise ValueError("ClampedCubic: x must be increasing, with two points or more")
        h = np.diff(x)
        slope = np.diff(y, axis=0) / h[:, None]
        # the slopes m_i at the points: m_0 = m_{n-1} = 0 and, inside, the C2 conditions
        # h_i m_{i-1} + 2 (h_{i-1} + h_i) m_i + h_{i-1} m_{i+1} = 3 (h_i s_{i-1} + h_{i-1} s_i)
        m = np.zeros_like(y)
        if n > 2:
            sub = h[2:]  # coefficient of m_{i-1} in row i (i = 2 .. n-2): h_i
            diag = 2 * (h[:-1] + h[1:])
            sup = h[:-2]  # coefficient of m_{i+1} in row i (i = 1 .. n-3): h_{i-1}
            rhs = 3 * (h[1:, None] * slope[:-1] + h[:-1, None] * slope[1:])
            m[1:-1] = _tridiagonal(sub, diag, sup, rhs)
        c = np.empty((4, n - 1, y.shape[1]))
        t = (m[:-1] + m[1:] - 2 * slope) / h[:, None]
        c[0] = t / h[:, None]
        c[1] = (slope - m[:-1]) / h[:, None] - t
        c[2] = m[:-1]
        c[3] = y[:-1]
        self.x, self.c = x, c

    def __call__(self, t, nu: int = 0) -> np.ndarray:
        """The ``nu``-th derivative at t, shape (M, d) (outside [x_0, x_{n-1}], the end
        pieces' polynomials, as scipy's ``extrapolate=True``)."""
        t = np.asarray(t, dtype=float).ravel()
        i = np.clip(np.searchsorted(self.x, t, side="right") - 1, 0, len(self.x) - 2)
        dt = (t - self.x[i])[:, None]
        c = self.c[:, i]
        if nu == 0:
            return ((c[0] * dt + c[1]) * dt + c[2]) * dt + c[3]
        if nu == 1:
            return (3 * c[0] * dt + 2 * c[1]) * dt + c[2]
        if nu == 2:
            return 6 * c[0] * dt + 2 * c[1]
        if nu == 3:
            return 6 * c[0] + 0 * dt
        return np.zeros((len(t), c.shape[-1]))


def _tridiagonal(sub, diag, sup, rhs) -> np.ndarray:
    """Solve a tridiagonal system (Thomas algorithm; the spline's is diagonally dominant):
    ``sub`` below the diagonal (n - 1), ``diag`` (n), ``sup`` above (n - 1), ``rhs`` (n, d)."""
    n = len(diag)
    cp = np.empty(max(n - 1, 0))
    dp = np.empty_like(rhs)
    cp_prev, dp_prev = 0.0, 0.0
    for i in range(n):
        denom = diag[i] - (sub[i - 1] * cp_prev if i else 0.0)
        if i < n - 1:
            cp[i] = sup[i] / denom
        dp[i] = (rhs[i] - (sub[i - 1] * dp_prev if i else 0.0)) / denom
        cp_prev = cp[i] if i < n - 1 else 0.0
        dp_prev = dp[i]
    out = np.empty_like(rhs)
    out[-1] = dp[-1]
    for i in range(n - 2, -1, -1):
        out[i] = dp[i] - cp[i] * out[i + 1]
    return out
