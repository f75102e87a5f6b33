"""Elementary functions (sin, cos, sqrt) on intervals and interval duals, and the ops tables
that run the model (:func:`hybrid_opt.kinematics._model.inverse_kinematics`: mm, rad) on them.

IEEE 754 requires ``sqrt`` to be correctly rounded (numpy uses the hardware square root,
scalar or SIMD), so one step would do; it gets two. ``sin`` and ``cos`` are not correctly
rounded: glibc's are within 1 ulp, and numpy's AVX-512 (SVML) kernels within 4 ulps. Their
results lie in [-1, 1], where an ulp is at most ``2**-52``; they are widened by the absolute
amount ``2**-48`` (16 ulps anywhere in [-1, 1], a factor of 4 above the worst documented
error) and clipped to [-1, 1]. An interval of sin/cos that contains a maximum or minimum of
the function (tested with a tolerance, so that an extremum within rounding distance of an end
counts as inside) gets the exact extreme value 1 or -1.

:data:`INTERVAL_OPS` and :data:`DUAL_OPS` make the model run unchanged on interval boxes
and on duals: the legs of a mechanism are constants of shape (m, 1) (legs along the first
axis) that broadcast against batches of shape (N,), as in ``NUMPY_OPS``. Both use the same
functions, which dispatch on the type of their argument (float,
:class:`~hybrid_opt.kinematics.Interval` or :class:`~hybrid_opt.kinematics.Dual`).
"""

from __future__ import annotations

import numpy as np

from hybrid_opt.kinematics._intervals import Dual, Interval, _new, _sound
from hybrid_opt.kinematics._model import Ops
from hybrid_opt.kinematics._rounding import _down_in, _up_in

__all__ = ["DUAL_OPS", "INTERVAL_OPS", "cos", "sin", "sqrt"]

_TRIG_PAD = 2.0**-48  # 16 ulps anywhere in [-1, 1]
_TWO_PI = 2.0 * np.pi
_TRIG_MAX_ARG = 2.0**40  # beyond this, sin/cos of an interval are just [-1, 1]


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
    squares, whose true values are >= 0; a lower bound below 0 is rounding or width, and an
    upper bound below 0 says nothing: it gives ``+inf``, as a ``nan`` bound does)."""
    with np.errstate(invalid="ignore", over="ignore"):
        lo = np.sqrt(np.maximum(x.lo, 0.0))
        hi = np.sqrt(x.hi)
        return _sound(np.maximum(_down_in(_down_in(lo)), 0.0), _up_in(_up_in(hi)))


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


def _column(c: np.ndarray) -> Interval:
    """A constant over m legs: the point interval of shape (m, 1) (legs along axis 0)."""
    c = np.asarray(c, dtype=float)[:, None]
    return _new(c, c)


#: the model on interval boxes: pose and delta components are :class:`Interval` s of shape
#: (N,); leg quantities come out with shape (m, N)
INTERVAL_OPS = Ops(sin=sin, cos=cos, sqrt=sqrt, column=_column, stacked=True)

#: the model on interval duals: components are :class:`Dual` s (or Intervals for constant
#: inputs); the same functions as :data:`INTERVAL_OPS`, which dispatch on the argument type
DUAL_OPS = Ops(sin=sin, cos=cos, sqrt=sqrt, column=_column, stacked=True)
