"""B-splines in exact rational arithmetic: the clamped uniform knots of the optimal planner's
splines, and the basis polynomials of each knot span as outward-rounded intervals.

The knots (floats of u in [0, 1]) are exact rationals, so the basis polynomials computed
with :class:`fractions.Fraction` are exact; rounding their coefficients outward once lets
:meth:`hybrid_opt.paths._pieces.PPolyPiece.from_bspline` enclose a spline (mm, rad or 1, as
its control points) with no unaccounted conversion error.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from hybrid_opt.errors import InputError
from hybrid_opt.kinematics import Interval

__all__ = ["BSplineControl", "clamped_uniform_knots"]


@dataclass(frozen=True, eq=False)
class BSplineControl:
    """A B-spline's knots, control points and degree, as the spline was built from them
    (read access for :mod:`hybrid_opt.certify._delta_hull`'s convex-hull bound).

    Attributes
    ----------
    knots : np.ndarray, shape (n + degree + 1,)
        Non-decreasing knots (u); the spline's base interval is ``[knots[degree], knots[n]]``.
    points : np.ndarray, shape (n, k)
        Control points (the spline's unit: mm, rad or 1), read-only.
    degree : int
    """

    knots: np.ndarray
    points: np.ndarray
    degree: int

    def active(self, a, b) -> tuple[np.ndarray, np.ndarray]:
        """The control points that act on each ``[a_i, b_i]``: indices ``first .. last``
        (inclusive), each shape (M,).

        On a knot span ``[t_s, t_{s+1}]`` (closed) the spline is the convex combination of
        control points ``s - degree .. s`` (B-spline basis functions are non-negative and sum
        to 1 there); ``[a_i, b_i]`` gets those of every span whose closed interval meets it,
        both spans at a knot included.
        """
        t, k = self.knots, self.degree
        n = self.points.shape[0]
        a = np.asarray(a, dtype=float)
        b = np.asarray(b, dtype=float)
        first = np.clip(np.searchsorted(t, a, side="left") - 1, k, n - 1) - k
        last = np.clip(np.searchsorted(t, b, side="right") - 1, k, n - 1)
        return first, np.maximum(last, first)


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
