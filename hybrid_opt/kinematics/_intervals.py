"""Vectorised interval arithmetic with outward rounding, and first-order interval duals.

An :class:`Interval` holds two float64 arrays ``lo <= hi`` of one shape and broadcasts like
numpy. Every operation returns an interval that contains the exact (real-arithmetic) result
for every choice of real operands inside the operand intervals: that is what makes the bounds
of :mod:`hybrid_opt.certify._path_proof` rigorous.

Rounding
--------
Each lower result is stepped down and each upper result stepped up by at least one unit in
the last place (ulp) after the floating-point operation, which rounds to nearest (error at
most half an ulp). The step is ``x -/+ (|x| * 2**-52 + 2**-1074)``: ``|x| * 2**-52`` is at
least ``ulp(x)`` for every finite ``x`` (an exact power-of-two scaling, or a rounding that
cannot fall below the representable ``ulp(x)``), and ``2**-1074`` (the smallest subnormal)
covers zero and the subnormals, so the result is at or beyond ``np.nextafter(x, -+inf)``
(1 or 2 ulps). It does the same job as ``np.nextafter`` at a fifth of its cost (measured:
13.6 against 103 microseconds for 6,000 values); ``tests/test_intervals.py`` checks it is
never inside ``np.nextafter``'s step. This assumes IEEE 754's default environment (round to
nearest, gradual underflow: no flush-to-zero), which :func:`check_float_environment`
verifies at import and each proof verifies again.

Elementary functions: IEEE 754 requires ``sqrt`` to be correctly rounded (numpy uses the
hardware square root, scalar or SIMD), so one step would do; it gets two. ``sin`` and ``cos``
are not correctly rounded: glibc's are within 1 ulp, and numpy's AVX-512 (SVML) kernels
within 4 ulps. Their results lie in [-1, 1], where an ulp is at most ``2**-52``; they are
widened by the absolute amount ``2**-48`` (16 ulps anywhere in [-1, 1], a factor of 4 above
the worst documented error) and clipped to [-1, 1]. An interval of sin/cos that contains a
maximum or minimum of the function (tested with a tolerance, so that an extremum within
rounding distance of an end counts as inside) gets the exact extreme value 1 or -1.

Division by an interval that contains 0 does **not** raise: it returns the entire real line
``[-inf, inf]`` in those elements (a useless but correct bound; a prover simply fails to
prove there). A quotient beyond the largest float is bounded by it (with an infinite
other end). Products of an infinite bound with 0, and a lower bound that overflows to
``+inf`` (or an upper one to ``-inf``), give ``nan``; a ``nan`` bound means "no
information": comparisons with it are False, so nothing is ever proven from it, and
:func:`intersect_lower` / :func:`intersect_upper` (the only places that combine two bounds of
the same quantity) ignore it in favour of the other bound.

Interval duals
--------------
A :class:`Dual` is a value interval and the interval of its derivatives with respect to ``p``
parameters (a trailing axis of length ``p`` on the derivative arrays): forward-mode
differentiation in interval arithmetic. If every input ``x_k(u)`` satisfies
``x_k(u) in value_k`` and ``x_k'(u) in deriv_k`` for every u of a box, every result does too
(each rule is the inclusion function of the real chain rule), so an evaluation of a smooth
function on duals encloses both its values and its derivatives over the box.

:data:`INTERVAL_OPS` and :data:`DUAL_OPS` make :func:`hybrid_opt.kinematics._model.
inverse_kinematics` run unchanged on interval boxes and on duals: the legs of a mechanism
are constants of shape (m, 1) (legs along the first axis) that broadcast against batches of
shape (N,), as in ``NUMPY_OPS``. Both use the same functions, which dispatch on the type of
their argument (float, :class:`Interval` or :class:`Dual`).
"""

from __future__ import annotations

import numpy as np

from hybrid_opt.kinematics._model import Ops

__all__ = [
    "DUAL_OPS",
    "INTERVAL_OPS",
    "Dual",
    "Interval",
    "check_float_environment",
    "cos",
    "down",
    "hull",
    "intersect",
    "intersect_lower",
    "intersect_upper",
    "sin",
    "sqrt",
    "up",
]

_ULP = 2.0**-52  # |x| * _ULP >= ulp(x) for every finite x
_TINY = 2.0**-1074  # the smallest subnormal
_MAX = float(np.finfo(float).max)
_TRIG_PAD = 2.0**-48  # 16 ulps anywhere in [-1, 1]
_TWO_PI = 2.0 * np.pi
_TRIG_MAX_ARG = 2.0**40  # beyond this, sin/cos of an interval are just [-1, 1]


def check_float_environment() -> None:
    """Raise ``RuntimeError`` unless numpy float64 arithmetic rounds to nearest and keeps
    subnormals (IEEE 754's default; a library built with ``-ffast-math`` can switch on
    flush-to-zero for the whole process), which the outward rounding relies on."""
    one = np.ones(1)
    tiny = np.full(1, _TINY)
    ok = (
        (one + 2.0**-53)[0] == 1.0  # a tie rounds to even: nearest, not upward
        and (one + 2.0**-52)[0] > 1.0
        and (one - 2.0**-54)[0] == 1.0  # not toward zero or downward
        and (tiny * one)[0] > 0.0  # subnormal operands are not treated as 0
        and (np.full(1, 2.0**-1022) / 4.0)[0] > 0.0  # subnormal results are not flushed
    )
    if not ok:
        raise RuntimeError(
            "hybrid_opt's interval arithmetic needs IEEE 754 default float arithmetic "
            "(round to nearest, no flush-to-zero); a loaded library changed the floating-point "
            "environment"
        )


def down(x: np.ndarray) -> np.ndarray:
    """A value at least one ulp below ``x`` (``<= np.nextafter(x, -inf)``), elementwise.

    Parameters
    ----------
    x : np.ndarray
        A floating-point result rounded to nearest.

    Returns
    -------
    np.ndarray
        A lower bound of the exact result ``x`` approximates (``-inf`` stays ``-inf``).
    """
    step = np.abs(x)
    step *= _ULP
    step += _TINY
    return x - step


def up(x: np.ndarray) -> np.ndarray:
    """A value at least one ulp above ``x`` (``>= np.nextafter(x, inf)``), elementwise."""
    step = np.abs(x)
    step *= _ULP
    step += _TINY
    return x + step


def _down_in(x: np.ndarray) -> np.ndarray:
    """:func:`down` in place on a temporary array ``x`` (one allocation fewer)."""
    step = np.abs(x)
    step *= _ULP
    step += _TINY
    x -= step
    return x


def _up_in(x: np.ndarray) -> np.ndarray:
    """:func:`up` in place on a temporary array ``x``."""
    step = np.abs(x)
    step *= _ULP
    step += _TINY
    x += step
    return x


def _new(lo: np.ndarray, hi: np.ndarray) -> Interval:
    out = object.__new__(Interval)
    out.lo = lo
    out.hi = hi
    return out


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
        """Midpoints (a float inside each interval for finite bounds)."""
        return 0.5 * self.lo + 0.5 * self.hi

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
        if isinstance(other, Interval):
            return _new(_down_in(self.lo + other.lo), _up_in(self.hi + other.hi))
        if isinstance(other, Dual):
            return NotImplemented
        if isinstance(other, float | int):
            if other == 0:
                return self
            return _new(_down_in(self.lo + other), _up_in(self.hi + other))
        o = np.asarray(other, dtype=float)
        return _new(_down_in(self.lo + o), _up_in(self.hi + o))

    __radd__ = __add__

    def __sub__(self, other) -> Interval:
        if isinstance(other, Interval):
            return _new(_down_in(self.lo - other.hi), _up_in(self.hi - other.lo))
        if isinstance(other, Dual):
            return NotImplemented
        if isinstance(other, float | int):
            if other == 0:
                return self
            return _new(_down_in(self.lo - other), _up_in(self.hi - other))
        o = np.asarray(other, dtype=float)
        return _new(_down_in(self.lo - o), _up_in(self.hi - o))

    def __rsub__(self, other) -> Interval:
        if isinstance(other, float | int):
            if other == 0:
                return -self
            return _new(_down_in(other - self.hi), _up_in(other - self.lo))
        o = np.asarray(other, dtype=float)
        return _new(_down_in(o - self.hi), _up_in(o - self.lo))

    def __mul__(self, other) -> Interval:
        if isinstance(other, Interval):
            if other is self:
                return self.square()
            a, b, c, d = self.lo, self.hi, other.lo, other.hi
            p1, p2, p3, p4 = a * c, a * d, b * c, b * d
            if type(p1) is not np.ndarray:  # 0-d operands give numpy scalars: no out=
                lo = np.minimum(np.minimum(p1, p2), np.minimum(p3, p4))
                hi = np.maximum(np.maximum(p1, p2), np.maximum(p3, p4))
                return _new(down(np.asarray(lo)), up(np.asarray(hi)))
            lo = np.minimum(p1, p2)
            hi = np.maximum(p1, p2, out=p1)
            np.minimum(lo, np.minimum(p3, p4), out=lo)
            np.maximum(hi, np.maximum(p3, p4, out=p3), out=hi)
            return _new(_down_in(lo), _up_in(hi))
        if isinstance(other, Dual):
            return NotImplemented
        if isinstance(other, float | int):
            return self._scale(float(other))
        o = np.asarray(other, dtype=float)
        p1, p2 = self.lo * o, self.hi * o
        return _new(_down_in(np.minimum(p1, p2)), _up_in(np.maximum(p1, p2)))

    __rmul__ = __mul__

    def _scale(self, c: float) -> Interval:
        if c == 0.0:
            z = np.zeros(self.shape)  # 0 * x = 0 for every real x, also unbounded ones
            return _new(z, z)
        if c == 1.0:
            return self
        if c > 0.0:
            return _new(_down_in(self.lo * c), _up_in(self.hi * c))
        return _new(_down_in(self.hi * c), _up_in(self.lo * c))

    def square(self) -> Interval:
        """``x**2`` of one variable: tight, ``[0, max]`` when the interval contains 0."""
        lo2 = self.lo * self.lo
        hi2 = self.hi * self.hi
        big = np.maximum(lo2, hi2)
        small = np.minimum(lo2, hi2)
        small = np.where((self.lo <= 0.0) & (self.hi >= 0.0), 0.0, small)
        return _new(np.maximum(_down_in(small), 0.0), _up_in(big))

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
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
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
            with np.errstate(over="ignore"):
                lo, hi = (self.lo / c, self.hi / c) if c > 0.0 else (self.hi / c, self.lo / c)
            return _new(_down_in(np.minimum(lo, _MAX)), _up_in(np.maximum(hi, -_MAX)))
        return self * Interval.point(other).reciprocal()

    def __rtruediv__(self, other) -> Interval:
        r = self.reciprocal()
        if isinstance(other, float | int) and other == 1:
            return r
        return r * other


# --- set operations -----------------------------------------------------------------------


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


# --- elementary functions -----------------------------------------------------------------


def _contains_phase(lo: np.ndarray, hi: np.ndarray, phase: float) -> np.ndarray:
    """Whether ``[lo, hi]`` may contain ``phase + 2 pi k`` for an integer k.

    Errs on the side of True: the float computation of ``(x - phase) / (2 pi)`` is off by a
    few ulps of ``|x| + 2`` (and 2 pi by 2.4e-16); the tolerance is far larger than that for
    every argument below ``2**40``.
    """
    tl = (lo - phase) / _TWO_PI
    th = (hi - phase) / _TWO_PI
    tol = 1e-12 * (1.0 + np.abs(tl))
    return np.ceil(tl - tol) <= np.floor(th + tol)


def _trig(x: Interval, f, max_phase: float, min_phase: float) -> Interval:
    lo, hi = x.lo, x.hi
    with np.errstate(invalid="ignore"):  # sin/cos of an infinite bound: handled below
        flo, fhi = f(lo), f(hi)
    vlo = np.minimum(flo, fhi) - _TRIG_PAD
    vhi = np.maximum(flo, fhi) + _TRIG_PAD
    vlo = np.where(_contains_phase(lo, hi, min_phase), -1.0, np.maximum(vlo, -1.0))
    vhi = np.where(_contains_phase(lo, hi, max_phase), 1.0, np.minimum(vhi, 1.0))
    wide = ~((hi - lo < 4.0) & (np.abs(lo) < _TRIG_MAX_ARG) & (np.abs(hi) < _TRIG_MAX_ARG))
    if np.any(wide):  # also catches non-finite bounds
        vlo = np.where(wide, -1.0, vlo)
        vhi = np.where(wide, 1.0, vhi)
    return _new(vlo, vhi)


def _interval_sin(x: Interval) -> Interval:
    return _trig(x, np.sin, 0.5 * np.pi, -0.5 * np.pi)


def _interval_cos(x: Interval) -> Interval:
    return _trig(x, np.cos, 0.0, np.pi)


def _interval_sqrt(x: Interval) -> Interval:
    """``sqrt`` on the non-negative part of ``x`` (the model only takes roots of sums of
    squares, whose true values are >= 0; a lower bound below 0 is rounding or width)."""
    with np.errstate(invalid="ignore"):
        lo = np.sqrt(np.maximum(x.lo, 0.0))
        hi = np.sqrt(x.hi)
    return _new(np.maximum(_down_in(_down_in(lo)), 0.0), _up_in(_up_in(hi)))


def _as_interval(x) -> Interval:
    if isinstance(x, Interval):
        return x
    return Interval.point(x)


def sin(x):
    """Interval (or dual) sine; a float or array argument is a point interval."""
    if isinstance(x, Dual):
        return Dual(sin(x.val), cos(x.val).expand() * x.der)
    return _interval_sin(_as_interval(x))


def cos(x):
    """Interval (or dual) cosine; a float or array argument is a point interval."""
    if isinstance(x, Dual):
        return Dual(cos(x.val), -(sin(x.val).expand() * x.der))
    return _interval_cos(_as_interval(x))


def sqrt(x):
    """Interval (or dual) square root; the dual derivative is ``x' / (2 sqrt(x))``, unbounded
    where the value interval reaches 0."""
    if isinstance(x, Dual):
        s = _interval_sqrt(x.val)
        return Dual(s, x.der * (0.5 * s.reciprocal()).expand())
    return _interval_sqrt(_as_interval(x))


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
        """``1 / x`` and ``-x' / x**2``."""
        r = self.val.reciprocal()
        return Dual(r, -(self.der * r.square().expand()))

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


def _column(c: np.ndarray) -> Interval:
    """A constant over m legs: the point interval of shape (m, 1) (legs along axis 0)."""
    c = np.asarray(c, dtype=float)[:, None]
    return _new(c, c)


check_float_environment()

#: the model on interval boxes: pose and delta components are :class:`Interval` s of shape
#: (N,); leg quantities come out with shape (m, N)
INTERVAL_OPS = Ops(sin=sin, cos=cos, sqrt=sqrt, column=_column, stacked=True)

#: the model on interval duals: components are :class:`Dual` s (or Intervals for constant
#: inputs); the same functions as :data:`INTERVAL_OPS`, which dispatch on the argument type
DUAL_OPS = Ops(sin=sin, cos=cos, sqrt=sqrt, column=_column, stacked=True)
