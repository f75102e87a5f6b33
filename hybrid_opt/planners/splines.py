"""Smooth functions of u in [0, 1] for the optimal planner: Delta(u) and the via offsets.

- ``Delta(u) = B(u) @ c``: a clamped uniform cubic B-spline; by the convex-hull property,
  control points within ``delta_bounds`` keep Delta within them for every u.
- ``offset(u) = phi(u) * (B(u) @ C)`` with ``phi(u) = 256 u^4 (1 - u)^4``: zero, with zero
  first, second and third derivatives, at both ends, so the path stays rest-to-rest and keeps
  its start and goal; ``0 <= phi <= 1``.
"""

from __future__ import annotations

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


def bump(u, deriv: int = 0) -> np.ndarray:
    """``phi(u) = 256 u^4 (1 - u)^4`` or its first or second u-derivative, shape (M,)."""
    u = np.asarray(u, dtype=float)
    v = u * (1 - u)
    dv = 1 - 2 * u
    if deriv == 0:
        return 256 * v**4
    if deriv == 1:
        return 1024 * v**3 * dv
    if deriv == 2:
        return 3072 * v**2 * dv**2 - 2048 * v**3
    raise ValueError(f"deriv must be 0..2, got {deriv}")


def offset_basis(u, n_ctrl: int, deriv: int = 0) -> np.ndarray:
    """Basis of the offset ``phi(u) B(u)`` (or its u-derivative), shape (len(u), n_ctrl)."""
    if deriv == 0:
        return bump(u)[:, None] * bspline_basis(u, n_ctrl)
    if deriv == 1:
        return bump(u, 1)[:, None] * bspline_basis(u, n_ctrl) + bump(u)[:, None] * bspline_basis(
            u, n_ctrl, 1
        )
    if deriv == 2:
        return (
            bump(u, 2)[:, None] * bspline_basis(u, n_ctrl)
            + 2 * bump(u, 1)[:, None] * bspline_basis(u, n_ctrl, 1)
            + bump(u)[:, None] * bspline_basis(u, n_ctrl, 2)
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
    """``phi(u) B(u) @ c`` for fixed control points c (n_ctrl, 3), with two derivatives, mm."""

    def __init__(self, c: np.ndarray):
        self._b = SplineFunction(c)

    def __call__(self, u, deriv: int = 0) -> np.ndarray:
        u = np.asarray(u, dtype=float)
        if deriv == 0:
            return bump(u)[:, None] * self._b(u)
        if deriv == 1:
            return bump(u, 1)[:, None] * self._b(u) + bump(u)[:, None] * self._b(u, 1)
        if deriv == 2:
            return (
                bump(u, 2)[:, None] * self._b(u)
                + 2 * bump(u, 1)[:, None] * self._b(u, 1)
                + bump(u)[:, None] * self._b(u, 2)
            )
        raise ValueError(f"deriv must be 0..2, got {deriv}")
