"""The interval arithmetic of :mod:`hybrid_opt.kinematics._intervals` written as CasADi ``SX``
expressions: an enclosure's program, to compile (mm, rad, ratios).

A :class:`SymInterval` holds two ``SX`` columns ``lo`` and ``hi`` (a leg axis of m entries, or
one), and each operation writes the very formulas of :class:`~hybrid_opt.kinematics.Interval`
and of :mod:`hybrid_opt.kinematics._elementary` (``sin``, ``cos``, ``sqrt``), in the same order
and with the same outward rounding (:mod:`hybrid_opt.kinematics._rounding`): the model runs
on it unchanged through :data:`SYM_INTERVAL_OPS`, and the function it gives, evaluated on
finite bounds, returns the numpy enclosure's bounds (tested: the same values; a zero bound's
sign may differ, as CasADi's fmin and fmax give their first operand on a tie where numpy's
minimum gives its second, and no test of a bound looks at the sign of a zero).

CasADi simplifies expressions as it builds them, and some of its rules are not exact in
floating point (``(x + 1) - 1`` becomes ``x``; ``fmax(x, -inf)``, the replacement of a ``nan``
bound, becomes ``x``). :func:`literal` switches that off while a program is built, so every
operation written is an operation evaluated. Only ``-(-x)`` is still shortened (exact).

One difference from numpy, and it is sound: a product's corner ``0 * inf`` (``nan``) is left
out of its bound by ``fmin``/``fmax`` where numpy's minimum passes it on (the whole line). The
corner's limit is 0, which the other corner at the same zero end provides, or else both
corners there are ``nan`` and the other end's corners are infinite with the right signs (or
every corner is ``nan``, which ``_sound`` makes the whole line). Boxes with infinite bounds
never reach the compiled programs in practice (they are poses and Delta boxes, mm and rad).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import casadi as ca
import numpy as np

from hybrid_opt.kinematics._elementary import _TRIG_MAX_ARG, _TRIG_PAD, _TWO_PI
from hybrid_opt.kinematics._intervals import _MAX
from hybrid_opt.kinematics._model import Ops
from hybrid_opt.kinematics._rounding import _TINY, _ULP

__all__ = ["SYM_INTERVAL_OPS", "SymInterval", "literal", "sym_concatenate"]

_INF = float("inf")


@contextlib.contextmanager
def literal() -> Iterator[None]:
    """Build SX expressions without CasADi's simplification on the fly (restored after)."""
    before = ca.GlobalOptions.getSimplificationOnTheFly()
    ca.GlobalOptions.setSimplificationOnTheFly(False)
    try:
        yield
    finally:
        ca.GlobalOptions.setSimplificationOnTheFly(before)


def _down(x):
    """:func:`~hybrid_opt.kinematics._rounding.down`: ``x - (|x| * 2**-52 + 2**-1074)``."""
    return x - (ca.fabs(x) * _ULP + _TINY)


def _up(x):
    return x + (ca.fabs(x) * _ULP + _TINY)


def _sound(lo, hi) -> SymInterval:
    """A ``nan`` lower bound made ``-inf``, a ``nan`` upper bound ``+inf`` (C's fmax/fmin)."""
    return SymInterval(ca.fmax(lo, -_INF), ca.fmin(hi, _INF))


def _const(x) -> ca.DM | float:
    return float(x) if isinstance(x, float | int) else ca.DM(np.asarray(x, dtype=float))


def _is_zero(x) -> bool:
    """A literal 0 (an interval plus or minus it is the interval itself, as in numpy's)."""
    return isinstance(x, float | int) and x == 0


def _ends(other) -> tuple:
    """The ends of the other operand of ``+`` and ``-``: an interval's, or a float's or an
    array's (a point)."""
    if isinstance(other, SymInterval):
        return other.lo, other.hi
    o = float(other) if isinstance(other, float | int) else _const(other)
    return o, o


class SymInterval:
    """Intervals ``[lo, hi]`` of SX columns, with :class:`~hybrid_opt.kinematics.Interval`'s
    operations (``+ - * /`` with intervals, floats and arrays either side, unary ``-``,
    indexing, ``x * x`` of one object as a square).

    Parameters
    ----------
    lo, hi : casadi.SX or casadi.DM
        Columns of one length (or 1x1, which broadcasts).
    """

    __slots__ = ("hi", "lo")

    def __init__(self, lo, hi):
        self.lo = lo
        self.hi = hi

    @staticmethod
    def point(x) -> SymInterval:
        """The point interval ``[x, x]`` (one object as both ends)."""
        return SymInterval(x, x)

    def __getitem__(self, idx) -> SymInterval:
        return SymInterval(self.lo[idx], self.hi[idx])

    def __neg__(self) -> SymInterval:
        return SymInterval(-self.hi, -self.lo)

    def __pos__(self) -> SymInterval:
        return self

    def __add__(self, other) -> SymInterval:
        if _is_zero(other):
            return self
        o_lo, o_hi = _ends(other)
        return _sound(_down(self.lo + o_lo), _up(self.hi + o_hi))

    __radd__ = __add__

    def __sub__(self, other) -> SymInterval:
        if _is_zero(other):
            return self
        o_lo, o_hi = _ends(other)
        return _sound(_down(self.lo - o_hi), _up(self.hi - o_lo))

    def __rsub__(self, other) -> SymInterval:
        if isinstance(other, float | int):
            if other == 0:
                return -self
            o = float(other)
        else:
            o = _const(other)
        return _sound(_down(o - self.hi), _up(o - self.lo))

    def __mul__(self, other) -> SymInterval:
        if isinstance(other, SymInterval):
            if other is self:
                return self.square()
            return _product(self.lo, self.hi, other.lo, other.hi)
        if isinstance(other, float | int):
            return self._scale(float(other))
        o = _const(other)
        p1, p2 = self.lo * o, self.hi * o
        return _sound(_down(ca.fmin(p1, p2)), _up(ca.fmax(p1, p2)))

    __rmul__ = __mul__

    def _scale(self, c: float) -> SymInterval:
        if c == 0.0:
            z = ca.DM.zeros(*self.lo.shape)
            return SymInterval(z, z)
        if c == 1.0:
            return self
        lo, hi = (self.lo, self.hi) if c > 0.0 else (self.hi, self.lo)
        return _sound(_down(lo * c), _up(hi * c))

    def square(self) -> SymInterval:
        """``x**2`` of one variable: ``[0, max]`` when the interval contains 0."""
        lo2 = self.lo * self.lo
        hi2 = self.hi * self.hi
        big = ca.fmax(lo2, hi2)
        small = ca.fmin(lo2, hi2)
        small = ca.if_else(ca.logic_and(self.lo <= 0.0, self.hi >= 0.0), 0.0, small)
        return _sound(ca.fmax(_down(small), 0.0), _up(big))

    def reciprocal(self) -> SymInterval:
        """``1 / x``; ``[-inf, inf]`` where the interval contains 0."""
        ok = ca.logic_or(self.lo > 0.0, self.hi < 0.0)
        lo = _down(ca.fmin(1.0 / self.hi, _MAX))
        hi = _up(ca.fmax(1.0 / self.lo, -_MAX))
        return SymInterval(ca.if_else(ok, lo, -_INF), ca.if_else(ok, hi, _INF))

    def __truediv__(self, other) -> SymInterval:
        if isinstance(other, SymInterval):
            out = self * other.reciprocal()
            ok = ca.logic_or(other.lo > 0.0, other.hi < 0.0)
            return SymInterval(ca.if_else(ok, out.lo, -_INF), ca.if_else(ok, out.hi, _INF))
        if isinstance(other, float | int):
            c = float(other)
            if c == 0.0:
                return SymInterval(
                    ca.DM.ones(*self.lo.shape) * -_INF, ca.DM.ones(*self.lo.shape) * _INF
                )
            lo, hi = (self.lo / c, self.hi / c) if c > 0.0 else (self.hi / c, self.lo / c)
            return _sound(_down(ca.fmin(lo, _MAX)), _up(ca.fmax(hi, -_MAX)))
        return self * SymInterval.point(_const(other)).reciprocal()

    def __rtruediv__(self, other) -> SymInterval:
        r = self.reciprocal()
        if isinstance(other, float | int) and other == 1:
            return r
        return r * other


def _product(a, b, c, d) -> SymInterval:
    """``[a, b] * [c, d]``: the extremes of the four corner products, rounded outward (a
    ``nan`` corner, ``0 * inf``, is left out: see the module's docstring)."""
    p1, p2, p3, p4 = a * c, a * d, b * c, b * d
    lo = ca.fmin(ca.fmin(p1, p2), ca.fmin(p3, p4))
    hi = ca.fmax(ca.fmax(p1, p2), ca.fmax(p3, p4))
    return _sound(_down(lo), _up(hi))


def sym_concatenate(parts: list) -> SymInterval:
    """Intervals joined along their leg axis."""
    return SymInterval(ca.vertcat(*(p.lo for p in parts)), ca.vertcat(*(p.hi for p in parts)))


def _contains_phase(lo, hi, phase: float):
    """:func:`hybrid_opt.kinematics._elementary._contains_phase`'s test, as SX (1 or 0)."""
    tl = (lo - phase) / _TWO_PI
    th = (hi - phase) / _TWO_PI
    tol = 1e-12 * (1.0 + ca.fabs(tl))
    return ca.ceil(tl - tol) <= ca.floor(th + tol)


def _trig(x: SymInterval, f, max_phase: float, min_phase: float) -> SymInterval:
    lo, hi = x.lo, x.hi
    flo, fhi = f(lo), f(hi)
    vlo = ca.fmin(flo, fhi) - _TRIG_PAD
    vhi = ca.fmax(flo, fhi) + _TRIG_PAD
    vlo = ca.if_else(_contains_phase(lo, hi, min_phase), -1.0, ca.fmax(vlo, -1.0))
    vhi = ca.if_else(_contains_phase(lo, hi, max_phase), 1.0, ca.fmin(vhi, 1.0))
    narrow = ca.logic_and(
        ca.logic_and(hi - lo < 4.0, ca.fabs(lo) < _TRIG_MAX_ARG), ca.fabs(hi) < _TRIG_MAX_ARG
    )
    return SymInterval(ca.if_else(narrow, vlo, -1.0), ca.if_else(narrow, vhi, 1.0))


def sym_sin(x: SymInterval) -> SymInterval:
    """Interval sine (:func:`hybrid_opt.kinematics._elementary.sin`)."""
    return _trig(x, ca.sin, 0.5 * np.pi, -0.5 * np.pi)


def sym_cos(x: SymInterval) -> SymInterval:
    """Interval cosine."""
    return _trig(x, ca.cos, 0.0, np.pi)


def sym_sqrt(x: SymInterval) -> SymInterval:
    """Interval square root on the non-negative part (an upper bound below 0 gives ``+inf``)."""
    lo = ca.sqrt(ca.fmax(x.lo, 0.0))
    hi = ca.sqrt(x.hi)
    return _sound(ca.fmax(_down(_down(lo)), 0.0), _up(_up(hi)))


def _column(c: np.ndarray) -> SymInterval:
    """A constant over m legs: the point interval of an m x 1 DM."""
    v = ca.DM(np.asarray(c, dtype=float))
    return SymInterval(v, v)


#: the model on symbolic intervals (legs along the SX column, as :data:`INTERVAL_OPS`)
SYM_INTERVAL_OPS = Ops(sin=sym_sin, cos=sym_cos, sqrt=sym_sqrt, column=_column, stacked=True)
