"""Smooth functions of u in [0, 1] for the optimal planner: Delta(u) and the via offsets.

- ``Delta(u) = B(u) @ c``: a clamped uniform cubic B-spline; by the convex-hull property,
  control points within ``delta_bounds`` keep Delta within them for every u.
- ``offset(u) = phi(u) * (B(u) @ C)`` with ``phi(u) = 256 u^4 (1 - u)^4``: zero, with zero
  first, second and third derivatives, at both ends, so the path stays rest-to-rest and keeps
  its start and goal; ``0 <= phi <= 1``.
"""

from __future__ import annotations

from functools import cache

import numpy as np
from scipy.interpolate import BSpline

DEGREE = 3


def knots(n_ctrl: int, degree: int = DEGREE) -> np.ndarray:
    """Clamped uniform knots on [0, 1] for ``n_ctrl`` control points."""
    inner = np.linspace(0.0, 1.0, n_ctrl - degree + 1)
    return np.concatenate([np.zeros(degree), inner, np.ones(degree)])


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
    u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
    t = knots(n_ctrl)
    out = np.empty((len(u), n_ctrl))
    eye = np.eye(n_ctrl)
    for j in range(n_ctrl):
        spl = BSpline(t, eye[j], DEGREE, extrapolate=False)
        if deriv:
            spl = spl.derivative(deriv)
        vals = spl(u)
        out[:, j] = np.nan_to_num(vals)
    # the right end: BSpline evaluates u = 1 on the last interval only when extrapolating
    end = np.isclose(u, 1.0)
    if end.any():
        for j in range(n_ctrl):
            spl = BSpline(t, eye[j], DEGREE, extrapolate=True)
            if deriv:
                spl = spl.derivative(deriv)
            out[end, j] = spl(u[end])
    return out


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
    """``B(u) @ c`` for fixed control points c (n_ctrl, k), with derivatives; fast to
    evaluate many times (the basis matrices are for building the NLP)."""

    def __init__(self, c: np.ndarray):
        c = np.asarray(c, dtype=float)
        self._spl = [BSpline(knots(c.shape[0]), c, DEGREE, extrapolate=True)]
        for _ in range(3):
            self._spl.append(self._spl[-1].derivative())

    def __call__(self, u, deriv: int = 0) -> np.ndarray:
        return self._spl[deriv](np.clip(np.asarray(u, dtype=float), 0.0, 1.0))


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
        if deriv == 3:  # the jerk stage (issue 11)
            return (
                bump(u, 3, z)[:, None] * self._b(u)
                + 3 * bump(u, 2, z)[:, None] * self._b(u, 1)
                + 3 * bump(u, 1, z)[:, None] * self._b(u, 2)
                + bump(u, 0, z)[:, None] * self._b(u, 3)
            )
        raise ValueError(f"deriv must be 0..3, got {deriv}")
