"""Outward rounding for the interval arithmetic: a float result (mm, rad or a ratio) stepped
down or up by at least one ulp, and the check of the float environment that relies on.

Each lower result is stepped down and each upper result stepped up by at least one unit in
the last place (ulp) after the floating-point operation, which rounds to nearest (error at
most half an ulp). The step is ``x -/+ (|x| * 2**-52 + 2**-1074)``: ``|x| * 2**-52`` is at
least ``ulp(x)`` for every finite ``x`` (an exact power-of-two scaling, or a rounding that
cannot fall below the representable ``ulp(x)``), and ``2**-1074`` (the smallest subnormal)
covers zero and the subnormals, so the result is at or beyond ``np.nextafter(x, -+inf)``
(1 or 2 ulps). It does the same job as ``np.nextafter`` at a fifth of its cost;
``tests/kinematics/test_intervals.py`` checks it is never inside ``np.nextafter``'s step.
This assumes IEEE 754's default environment (round to nearest, gradual underflow: no
flush-to-zero), which :func:`check_float_environment` verifies at import and each proof
verifies again.
"""

from __future__ import annotations

import numpy as np

__all__ = ["check_float_environment", "down", "up"]

_ULP = 2.0**-52  # |x| * _ULP >= ulp(x) for every finite x
_TINY = 2.0**-1074  # the smallest subnormal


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


check_float_environment()
