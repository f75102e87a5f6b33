"""The nominal path of a segment: through its pass-through waypoints, rest at both ends.

Between two stops ``W_0`` and ``W_m`` a segment may pass through waypoints ``W_1 .. W_{m-1}``
at ``u_j = j / m``. Each piece ``[u_j, u_{j+1}]`` is a septic Hermite polynomial in pose
space with, at both of its knots, the pose, a velocity, and zero acceleration and jerk:

- at the stops the velocity is zero too, so with no pass-through waypoint the segment is
  exactly the paper's septic rest-to-rest polynomial (eqs. 15-17);
- at a pass-through waypoint each coordinate's velocity is the harmonic mean of the slopes
  of its two neighbouring chords (Fritsch-Butland), and zero where the coordinate turns
  back (the chords' slopes differ in sign) or stays: the velocity, acceleration and jerk
  are continuous through the waypoint, and a coordinate never overshoots the range of its
  two neighbouring waypoints (the harmonic mean is at most twice the smaller slope).

Units: mm and rad per unit of u (and its powers).
"""

from __future__ import annotations

import weakref
from fractions import Fraction
from functools import cache, cached_property
from typing import TYPE_CHECKING

import numpy as np

from hybrid_opt.errors import InputError
from hybrid_opt.paths._septic_path import nominal_poses

if TYPE_CHECKING:
    from hybrid_opt.problem import Problem

__all__ = ["NominalPath", "hermite_velocities", "nominal_of", "nominal_piece_of"]


@cache
def _septic_hermite() -> np.ndarray:
    """Coefficients (low to high, t in [0, 1]) of the septic Hermite basis with zero second
    and third derivatives at both ends: rows h00 (value at 0), h01 (value at 1), h10 (slope
    at 0), h11 (slope at 1)."""
    rows = []
    for target in ((1, 0, 0, 0), (0, 1, 0, 0), (0, 0, 1, 0), (0, 0, 0, 1)):
        p0, p1, v0, v1 = (Fraction(x) for x in target)
        # conditions on c0..c7: p(0), p'(0), p''(0), p'''(0), p(1), p'(1), p''(1), p'''(1)
        a = [[Fraction(0)] * 8 for _ in range(8)]
        b = [p0, v0, Fraction(0), Fraction(0), p1, v1, Fraction(0), Fraction(0)]
        a[0][0] = Fraction(1)
        a[1][1] = Fraction(1)
        a[2][2] = Fraction(2)
        a[3][3] = Fraction(6)
        for k in range(8):
            a[4][k] = Fraction(1)
            a[5][k] = Fraction(k)
            a[6][k] = Fraction(k * (k - 1))
            a[7][k] = Fraction(k * (k - 1) * (k - 2))
        rows.append(_solve(a, b))
    return np.array([[float(c) for c in r] for r in rows])


def _solve(a, b):
    """Gaussian elimination in exact rationals (an 8x8 system, once)."""
    n = len(b)
    m = [[*row[:], b[i]] for i, row in enumerate(a)]
    for col in range(n):
        piv = next(r for r in range(col, n) if m[r][col] != 0)
        m[col], m[piv] = m[piv], m[col]
        for r in range(n):
            if r != col and m[r][col] != 0:
                f = m[r][col] / m[col][col]
                m[r] = [x - f * y for x, y in zip(m[r], m[col], strict=True)]
    return [m[i][n] / m[i][i] for i in range(n)]


def hermite_velocities(waypoints: np.ndarray) -> np.ndarray:
    """Velocities (per unit u) at the waypoints of a segment: zero at both stops, the
    Fritsch-Butland harmonic mean of the neighbouring chords' slopes at a pass-through
    waypoint (zero where a coordinate turns back or stays), shape (m + 1, 6)."""
    w = np.asarray(waypoints, dtype=float)
    m = len(w) - 1
    slopes = np.diff(w, axis=0) * m  # chord slopes per unit u, (m, 6)
    v = np.zeros_like(w)
    if m >= 2:
        left, right = slopes[:-1], slopes[1:]
        same = left * right > 0
        with np.errstate(divide="ignore", invalid="ignore"):
            harmonic = 2.0 * left * right / (left + right)
        v[1:-1] = np.where(same, harmonic, 0.0)
    return v


class NominalPath:
    """The nominal path of a segment through its waypoints (module docstring).

    Parameters
    ----------
    waypoints : array_like, shape (m + 1, 6)
        The stop at the start, the pass-through waypoints, the stop at the end (mm, rad).
    """

    def __init__(self, waypoints):
        w = np.asarray(waypoints, dtype=float)
        if w.ndim != 2 or w.shape[1] != 6 or len(w) < 2 or not np.all(np.isfinite(w)):
            raise InputError("a nominal path needs at least two finite poses of 6 values")
        self.waypoints = w
        self.m = len(w) - 1
        self.knots = np.linspace(0.0, 1.0, self.m + 1)
        self.velocities = hermite_velocities(w)
        basis = _septic_hermite()
        h = 1.0 / self.m
        c = np.zeros((8, self.m, 6))
        for j in range(self.m):
            # in powers of t = (u - u_j) / h, then of (u - u_j): divide by h^k
            coef_t = (
                np.outer(basis[0], w[j])
                + np.outer(basis[1], w[j + 1])
                + h * np.outer(basis[2], self.velocities[j])
                + h * np.outer(basis[3], self.velocities[j + 1])
            )
            c[:, j, :] = (coef_t / h ** np.arange(8)[:, None])[::-1]  # PPoly: high to low
        self._coef = c

    @cached_property
    def ppoly(self):
        """The path as a scipy ``PPoly`` in u; built on first use, so that a plain problem
        (the septic, :func:`nominal_poses`) never imports ``scipy.interpolate``."""
        from scipy.interpolate import PPoly

        return PPoly(self._coef, self.knots)

    @cached_property
    def _derivs(self) -> list:
        return [self.ppoly] + [self.ppoly.derivative(k) for k in (1, 2, 3)]

    @property
    def start(self) -> np.ndarray:
        return self.waypoints[0]

    @property
    def goal(self) -> np.ndarray:
        return self.waypoints[-1]

    @property
    def passes(self) -> np.ndarray:
        """The pass-through waypoints, shape (m - 1, 6)."""
        return self.waypoints[1:-1]

    def poses(self, u, order: int = 0) -> np.ndarray:
        """Poses (or their k-th u-derivative, k <= 3) at u, shape (N, 6). With no pass-through
        waypoint this is :func:`hybrid_opt.paths.nominal_poses` (the paper's septic) itself."""
        if order not in (0, 1, 2, 3):
            raise InputError(f"order must be 0..3, got {order}")
        u = np.asarray(u, dtype=float)
        if self.m == 1:
            return nominal_poses(self.start, self.goal, u, order)
        return np.asarray(self._derivs[order](np.clip(u, 0.0, 1.0)))


#: each problem's nominal path, built once and forgotten with the problem
_NOMINALS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def nominal_of(problem: Problem) -> NominalPath:
    """The nominal path of a problem: the paper's septic from ``start`` to ``goal``, or the
    path through the pass-through waypoints ``via`` (a task's segment). Built once per
    problem."""
    path = _NOMINALS.get(problem)
    if path is None:
        path = NominalPath(np.vstack([problem.start, *problem.via, problem.goal]))
        _NOMINALS[problem] = path
    return path


def nominal_piece_of(problem: Problem):
    """The nominal poses as an enclosure piece, or None for the septic (which
    :class:`~hybrid_opt.paths.PathEnclosure` encloses itself)."""
    if not problem.via:
        return None
    from hybrid_opt.paths._pieces import PPolyPiece

    return PPolyPiece.from_ppoly(nominal_of(problem).ppoly)
