"""Vectorised interval arithmetic with outward rounding, and first-order interval duals.

An :class:`Interval` holds two float64 arrays ``lo <= hi`` of one shape and broadcasts like
numpy. Every operation returns an interval that contains the exact (real-arithmetic) result
for every choice of real operands inside the operand intervals (bounds rounded outward by
:mod:`hybrid_opt.kinematics._rounding`): what makes the proofs' bounds rigorous (mm, ratios).

Division by an interval that contains 0 does **not** raise: it returns the entire real line
``[-inf, inf]`` in those elements (a useless but correct bound; a prover simply fails to
prove there). A quotient beyond the largest float is bounded by it (with an infinite
other end).

No bound is ever ``nan``. Where the float formula of a bound gives ``nan`` (an infinite bound
times 0, ``inf - inf``, a lower bound that overflows to ``+inf`` and is then rounded down, or
an upper one to ``-inf``), that bound becomes the infinite bound of its side (``-inf`` below,
``+inf`` above): always a correct bound. In each of those cases the other bound is infinite
too (a product's four corner products give ``nan`` to both bounds at once), so the interval
is the whole line ``[-inf, inf]``: no information, from which nothing is proven. The
operations evaluate under a local :func:`numpy.errstate` that silences the invalid and
overflow flags of exactly those cases, so no ``RuntimeWarning`` reaches the caller, also
under ``python -W error``. :func:`intersect_lower` / :func:`intersect_upper` and
:func:`intersect` still ignore a ``nan`` bound of arrays built outside this module.

Interval duals
--------------
A :class:`Dual` is a value interval and the interval of its derivatives with respect to ``p``
parameters (a trailing axis of length ``p`` on the derivative arrays): forward-mode
differentiation in interval arithmetic. If every input ``x_k(u)`` satisfies
``x_k(u) in value_k`` and ``x_k'(u) in deriv_k`` for every u of a box, every result does too
(each rule is the inclusion function of the real chain rule), so an evaluation of a smooth
function on duals encloses both its values and its derivatives over the box. The two types
live together: an Interval's operators leave a Dual operand to the Dual's reflected ones.
"""

from __future__ import annotations

import numpy as np

from hybrid_opt.kinematics._rounding import _down_in, _up_in, down, up

__all__ = [
    "Dual",
    "Interval",
    "concatenate",
    "hull",
    "intersect",
    "intersect_lower",
    "intersect_upper",
]

_MAX = float(np.finfo(float).max)
_QUIET = {"invalid": "ignore", "over": "ignore"}  # 0 * inf, inf - inf, overflow: see _sound


def _new(lo: np.ndarray, hi: np.ndarray) -> Interval:
    out = object.__new__(Interval)
    out.lo = lo
    out.hi = hi
    return out


def _sound(lo: np.ndarray, hi: np.ndarray) -> Interval:
    """The interval of freshly computed, outward-rounded bounds with each ``nan`` lower bound
    replaced by ``-inf`` and each ``nan`` upper bound by ``+inf`` (in place on arrays)."""
    if type(lo) is np.ndarray and type(hi) is np.ndarray:
        np.fmax(lo, -np.inf, out=lo)  # fmax(nan, -inf) is -inf; every other value is kept
        np.fmin(hi, np.inf, out=hi)
        return _new(lo, hi)
    return _new(np.fmax(lo, -np.inf), np.fmin(hi, np.inf))


class Interval:
    """Intervals ``[lo, hi]`` elementwise over numpy arrays, with outward rounding.

    Parameters
    ----------
    lo : array_like
        Lower bounds.
    hi : array_like, optional
        Upper bounds, broadcastable with ``lo`` (default: ``lo``, a point interval).

    Notes
    -----
    Supports ``+ - * /`` between intervals, floats and arrays (either side; an array is a
    point interval of exactly its floats), unary ``-``, indexing (``x[k]`` indexes both
    bounds) and ``x * x`` of one object as a square (``[0, ...]`` when it contains 0, not
    the product of two independent intervals). Division by an interval containing 0 gives
    ``[-inf, inf]`` there (see the module docstring).
    """

    __slots__ = ("hi", "lo")
    __array_ufunc__ = None  # ndarray <op> Interval defers to the reflected method below

    def __init__(self, lo, hi=None):
        lo = np.asarray(lo, dtype=float)
        hi = lo if hi is None else np.asarray(hi, dtype=float)
        if lo.shape != hi.shape:
            lo, hi = np.broadcast_arrays(lo, hi)
        if np.any(lo > hi):
            raise ValueError("Interval needs lo <= hi")
        self.lo = lo
        self.hi = hi

    # --- construction and inspection ------------------------------------------------------

    @staticmethod
    def point(x) -> Interval:
        """The point interval ``[x, x]`` of exactly the floats of ``x``."""
        x = np.asarray(x, dtype=float)
        return _new(x, x)

    @staticmethod
    def entire(shape) -> Interval:
        """``[-inf, inf]`` of the given shape."""
        return _new(np.full(shape, -np.inf), np.full(shape, np.inf))

    @property
    def shape(self) -> tuple:
        """The broadcast shape of the bounds."""
        return np.broadcast_shapes(self.lo.shape, self.hi.shape)

    def __len__(self) -> int:
        return self.shape[0]

    def mid(self) -> np.ndarray:
        """Midpoints (a float inside each interval for finite bounds, 0 for the whole line)."""
        with np.errstate(invalid="ignore"):
            m = 0.5 * self.lo + 0.5 * self.hi
        return np.where(np.isnan(m), 0.0, m)

    def width(self) -> np.ndarray:
        """``hi - lo`` rounded up."""
        return up(self.hi - self.lo)

    def mag(self) -> np.ndarray:
        """``max |x|`` over each interval (exact)."""
        return np.maximum(np.abs(self.lo), np.abs(self.hi))

    def contains(self, x) -> np.ndarray:
        """Whether ``lo <= x <= hi`` elementwise."""
        x = np.asarray(x, dtype=float)
        return (self.lo <= x) & (x <= self.hi)

    def __getitem__(self, idx) -> Interval:
        return _new(self.lo[idx], self.hi[idx])

    def expand(self) -> Interval:
        """The interval with a trailing axis of length 1 (``x[..., None]``)."""
        return _new(self.lo[..., None], self.hi[..., None])

    def broadcast_to(self, shape) -> Interval:
        """Both bounds broadcast to ``shape`` (read-only views)."""
        return _new(np.broadcast_to(self.lo, shape), np.broadcast_to(self.hi, shape))

    def __repr__(self) -> str:
        return f"Interval(lo={self.lo!r}, hi={self.hi!r})"

    def __bool__(self):
        raise TypeError("the truth value of an Interval is ambiguous")

    # --- arithmetic -----------------------------------------------------------------------

    def __neg__(self) -> Interval:
        return _new(-self.hi, -self.lo)

    def __pos__(self) -> Interval:
        return self

    def __add__(self, other) -> Interval:
        if isinstance(other, Dual):
            return NotImplemented
        if isinstance(other, Interval):
            o_lo, o_hi = other.lo, other.hi
        elif isinstance(other, float | int):
            if other == 0:
                return self
            o_lo = o_hi = other
        else:
            o_lo = o_hi = np.asarray(other, dtype=float)
        with np.errstate(**_QUIET):
            return _sound(_down_in(self.lo + o_lo), _up_in(self.hi + o_hi))

    __radd__ = __add__

    def __sub__(self, other) -> Interval:
        if isinstance(other, Dual):
            return NotImplemented
        if isinstance(other, Interval):
            o_lo, o_hi = other.lo, other.hi
        elif isinstance(other, float | int):
            if other == 0:
                return self
            o_lo = o_hi = other
        else:
            o_lo = o_hi = np.asarray(other, dtype=float)
        with np.errstate(**_QUIET):
            return _sound(_down_in(self.lo - o_hi), _up_in(self.hi - o_lo))

    def __rsub__(self, other) -> Interval:
        if isinstance(other, float | int):
            if other == 0:
                return -self
            o = other
        else:
            o = np.asarray(other, dtype=float)
        with np.errstate(**_QUIET):
            return _sound(_down_in(o - self.hi), _up_in(o - self.lo))

    def __mul__(self, other) -> Interval:
        if isinstance(other, Interval):
            if other is self:
                return self.square()
            with np.errstate(**_QUIET):
                return _product(self.lo, self.hi, other.lo, other.hi)
        if isinstance(other, Dual):
            return NotImplemented
        if isinstance(other, float | int):
            return self._scale(float(other))
        o = np.asarray(other, dtype=float)
        with np.errstate(**_QUIET):
            p1, p2 = self.lo * o, self.hi * o  # np.minimum/maximum pass a nan on to both
            return _sound(_down_in(np.minimum(p1, p2)), _up_in(np.maximum(p1, p2)))

    __rmul__ = __mul__

    def _scale(self, c: float) -> Interval:
        if c == 0.0:
            z = np.zeros(self.shape)  # 0 * x = 0 for every real x, also unbounded ones
            return _new(z, z)
        if c == 1.0:
            return self
        lo, hi = (self.lo, self.hi) if c > 0.0 else (self.hi, self.lo)
        with np.errstate(**_QUIET):  # c = inf or nan: a nan bound, made infinite by _sound
            return _sound(_down_in(lo * c), _up_in(hi * c))

    def square(self) -> Interval:
        """``x**2`` of one variable: tight, ``[0, max]`` when the interval contains 0."""
        with np.errstate(**_QUIET):
            lo2 = self.lo * self.lo
            hi2 = self.hi * self.hi
            big = np.maximum(lo2, hi2)
            small = np.minimum(lo2, hi2)
            small = np.where((self.lo <= 0.0) & (self.hi >= 0.0), 0.0, small)
            # a lower bound that overflowed to +inf rounds down to nan: 0 is a lower bound
            return _sound(np.fmax(_down_in(small), 0.0), _up_in(big))

    def __pow__(self, n: int) -> Interval:
        """Integer power ``n >= 0`` of one variable (even powers are non-negative)."""
        if not isinstance(n, int | np.integer) or n < 0:
            raise ValueError("only integer powers n >= 0")
        if n == 0:
            one = np.ones(self.shape)
            return _new(one, one)
        if n == 1:
            return self
        if n % 2 == 0:
            return (self ** (n // 2)).square()
        return self * (self ** (n - 1))

    def reciprocal(self) -> Interval:
        """``1 / x``; ``[-inf, inf]`` where the interval contains 0."""
        ok = (self.lo > 0.0) | (self.hi < 0.0)
        with np.errstate(divide="ignore", **_QUIET):
            # an overflow (1 / a subnormal) is beyond the largest float, not unknown
            lo = _down_in(np.minimum(1.0 / self.hi, _MAX))
            hi = _up_in(np.maximum(1.0 / self.lo, -_MAX))
        if not np.all(ok):
            lo = np.where(ok, lo, -np.inf)
            hi = np.where(ok, hi, np.inf)
        return _new(lo, hi)

    def __truediv__(self, other) -> Interval:
        if isinstance(other, Interval):
            out = self * other.reciprocal()
            ok = (other.lo > 0.0) | (other.hi < 0.0)
            if not np.all(ok):  # [-inf, inf] there, also where 0 * inf gave nan
                out = _new(np.where(ok, out.lo, -np.inf), np.where(ok, out.hi, np.inf))
            return out
        if isinstance(other, Dual):
            return NotImplemented
        if isinstance(other, float | int):
            c = float(other)
            if c == 0.0:
                return Interval.entire(self.shape)
            with np.errstate(**_QUIET):
                lo, hi = (self.lo / c, self.hi / c) if c > 0.0 else (self.hi / c, self.lo / c)
                return _sound(_down_in(np.minimum(lo, _MAX)), _up_in(np.maximum(hi, -_MAX)))
        return self * Interval.point(other).reciprocal()

    def __rtruediv__(self, other) -> Interval:
        r = self.reciprocal()
        if isinstance(other, float | int) and other == 1:
            return r
        return r * other


def _product(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray) -> Interval:
    """``[a, b] * [c, d]``: the extremes of the four corner products, rounded outward. A
    corner ``0 * inf`` is ``nan``, which np.minimum / np.maximum pass on to both bounds: the
    whole line there (call under ``np.errstate(**_QUIET)``)."""
    p1, p2, p3, p4 = a * c, a * d, b * c, b * d
    if type(p1) is not np.ndarray:  # 0-d operands give numpy scalars: no out=
        lo = np.minimum(np.minimum(p1, p2), np.minimum(p3, p4))
        hi = np.maximum(np.maximum(p1, p2), np.maximum(p3, p4))
        return _sound(down(np.asarray(lo)), up(np.asarray(hi)))
    lo = np.minimum(p1, p2)
    hi = np.maximum(p1, p2, out=p1)
    np.minimum(lo, np.minimum(p3, p4), out=lo)
    np.maximum(hi, np.maximum(p3, p4, out=p3), out=hi)
    return _sound(_down_in(lo), _up_in(hi))


# --- set operations -----------------------------------------------------------------------


def concatenate(parts: list, new_axis: bool = False):
    """Intervals or Duals joined along their first axis, or stacked along a new first axis
    (``new_axis``); each part's bounds broadcast to its shape first (exact: no rounding)."""
    if isinstance(parts[0], Dual):
        return Dual(
            concatenate([p.val for p in parts], new_axis),
            concatenate([p.der for p in parts], new_axis),
        )
    join = np.stack if new_axis else np.concatenate
    return _new(
        join([np.broadcast_to(p.lo, p.shape) for p in parts]),
        join([np.broadcast_to(p.hi, p.shape) for p in parts]),
    )


def hull(a: Interval, b: Interval) -> Interval:
    """The smallest intervals containing both ``a`` and ``b`` (elementwise)."""
    return _new(np.minimum(a.lo, b.lo), np.maximum(a.hi, b.hi))


def intersect(a: Interval, b: Interval) -> Interval:
    """Intersection of two enclosures of the same quantity (a ``nan`` bound is ignored).

    Both contain the true value, so the intersection contains it too (and is not empty).
    """
    return _new(np.fmax(a.lo, b.lo), np.fmin(a.hi, b.hi))


def intersect_lower(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The better of two lower bounds of one quantity; a ``nan`` (no information) is ignored."""
    return np.fmax(a, b)


def intersect_upper(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The better of two upper bounds of one quantity; a ``nan`` is ignored."""
    return np.fmin(a, b)


# --- interval duals -----------------------------------------------------------------------


class Dual:
    """A first-order interval dual: values and derivatives w.r.t. ``p`` parameters.

    Parameters
    ----------
    val : Interval, shape S
        Enclosure of the values.
    der : Interval, shape S + (p,)
        Enclosure of the derivatives with respect to each of the ``p`` parameters (a
        trailing axis; ``p = 1`` for one path parameter u).

    Notes
    -----
    Arithmetic with floats, arrays and :class:`Interval` s treats them as constants (zero
    derivative). ``x * x`` of one object is a square (tight value, derivative ``2 x x'``).
    Indexing ``x[k]`` indexes the leading axes of both parts.
    """

    __slots__ = ("der", "val")
    __array_ufunc__ = None

    def __init__(self, val: Interval, der: Interval):
        self.val = val
        self.der = der

    @staticmethod
    def variable(val: Interval, der: Interval) -> Dual:
        """A dual input: ``val`` (shape S) with derivative ``der`` (shape S or S + (p,));
        a derivative of shape S gets ``p = 1``."""
        if der.lo.ndim == val.lo.ndim:
            der = der.expand()
        return Dual(val, der)

    @property
    def shape(self) -> tuple:
        return self.val.shape

    def __getitem__(self, idx) -> Dual:
        return Dual(self.val[idx], self.der[idx])

    def __repr__(self) -> str:
        return f"Dual(val={self.val!r}, der={self.der!r})"

    def __bool__(self):
        raise TypeError("the truth value of a Dual is ambiguous")

    def __neg__(self) -> Dual:
        return Dual(-self.val, -self.der)

    def __pos__(self) -> Dual:
        return self

    def __add__(self, other) -> Dual:
        if isinstance(other, Dual):
            return Dual(self.val + other.val, self.der + other.der)
        return Dual(self.val + other, self.der)

    __radd__ = __add__

    def __sub__(self, other) -> Dual:
        if isinstance(other, Dual):
            return Dual(self.val - other.val, self.der - other.der)
        return Dual(self.val - other, self.der)

    def __rsub__(self, other) -> Dual:
        return Dual(other - self.val, -self.der)

    def __mul__(self, other) -> Dual:
        if isinstance(other, Dual):
            if other is self:
                return Dual(self.val.square(), self.der * (2.0 * self.val).expand())
            return Dual(
                self.val * other.val,
                self.der * other.val.expand() + self.val.expand() * other.der,
            )
        if isinstance(other, Interval):
            return Dual(self.val * other, self.der * other.expand())
        if isinstance(other, float | int):
            return Dual(self.val * other, self.der * other)
        o = np.asarray(other, dtype=float)
        return Dual(self.val * o, self.der * o[..., None])

    __rmul__ = __mul__

    def reciprocal(self) -> Dual:
        """``1 / x`` and ``-x' / x**2``; both the whole line where the value interval contains 0
        (a pole: no derivative bound holds across it)."""
        v = self.val
        r = v.reciprocal()
        der = -(self.der * r.square().expand())
        ok = (v.lo > 0.0) | (v.hi < 0.0)
        if not np.all(ok):
            pole = ~ok[..., None]
            der = _new(np.where(pole, -np.inf, der.lo), np.where(pole, np.inf, der.hi))
        return Dual(r, der)

    def __truediv__(self, other) -> Dual:
        if isinstance(other, Dual):
            return self * other.reciprocal()
        if isinstance(other, Interval):
            return self * other.reciprocal()
        if isinstance(other, float | int):
            return Dual(self.val / other, self.der / other)
        return self * Interval.point(other).reciprocal()

    def __rtruediv__(self, other) -> Dual:
        r = self.reciprocal()
        if isinstance(other, float | int) and other == 1:
            return r
        return r * other
