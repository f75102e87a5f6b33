"""Field types of the robot and problem files: validators and the limits they enforce.

Each validator takes a value as a file holds it and returns it normalised (a float, a tuple
of floats) or raises ``ValueError`` with the text that becomes the field's message. Lengths in
mm, angles in rad (a pose's alpha, beta, gamma), times in s, masses in kg, forces in N,
moments in N mm, inertia in kg mm^2.

Limits that keep a valid-looking file from running for hours or out of memory are part of
the contract (:data:`LIMITS`): samples, the greedy detour's grid, the control rate, the rows
of a profile, the size of poses and of the name.
"""

from __future__ import annotations

import math
from typing import Annotated, Any

from pydantic import AfterValidator, BeforeValidator

__all__ = [
    "LIMITS",
    "Finite",
    "Fraction",
    "Inertia",
    "Name",
    "Nine",
    "NonNegative",
    "NonNegativeMM",
    "Pose",
    "Positive",
    "PositiveMM",
    "PositiveNine",
    "Six",
    "Three",
    "Vec3",
]

#: what a problem file may ask for on this machine (docs/safety.md, "Hostile input")
LIMITS = {
    "samples": 2001,  # ~6 s per planner at 2001 (the paper uses 101)
    "detour_sizes": 1000,  # detour.max_offset / detour.step: 6 via points per size and sample
    "greedy_trials": 200_000,  # samples x detour sizes (greedy_fails: 2001 x 1000 took 110 s)
    "max_offset_mm": 1000.0,
    "rate_hz": 10_000.0,
    # a control period of at most 1 s: below, a profile holds a move of seconds in a row or
    # two, and every stop rests up to a period on the clock
    "rate_hz_min": 1.0,
    # the longest profile written, in control periods (e.g. 500 s at 100 Hz; the timing's
    # verification evaluates 20 points per period): a task's dwells are counted at load
    "profile_rows": 50_000,
    "position_mm": 10_000.0,  # |x|, |y|, |z| of a pose
    "angle_rad": 2 * math.pi,  # |alpha|, |beta|, |gamma| of a pose
    "name_chars": 200,
}

# --- field types ------------------------------------------------------------------------------


def _finite(v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise ValueError(f"must be a number, got {v!r}")
    if not math.isfinite(v):
        raise ValueError(f"must be a finite number, got {v!r}")
    return float(v)


def _vector(n: int):
    def check(v: Any) -> tuple[float, ...]:
        if not isinstance(v, list | tuple):
            raise ValueError(f"must be a list of {n} numbers, got {v!r}")
        if len(v) != n:
            raise ValueError(f"must have {n} values, got {len(v)}")
        return tuple(_finite(x) for x in v)

    return check


def _one_or_nine(v: Any) -> tuple[float, ...]:
    if isinstance(v, list | tuple):
        return _vector(9)(v)
    return (_finite(v),) * 9


def _scalar_or_three(v: Any) -> tuple[float, ...]:
    if isinstance(v, list | tuple):
        return _vector(3)(v)
    return (_finite(v),) * 3


def _inertia_entries(v: Any) -> tuple[tuple[float, ...], ...]:
    """Three principal moments or a 3x3 matrix (rows), as a 3x3 tuple of finite floats; its
    symmetry and definiteness are checked with the body's mass (``BodySpec``)."""
    if not isinstance(v, list | tuple) or len(v) != 3:
        raise ValueError(f"must be 3 values (principal moments) or a 3x3 matrix, got {_short(v)}")
    if all(isinstance(row, list | tuple) for row in v):
        rows = []
        for i, row in enumerate(v):
            if len(row) != 3:
                raise ValueError(f"row {i} must have 3 values, got {len(row)}")
            rows.append(tuple(_finite(x) for x in row))
        return tuple(rows)
    d = tuple(_finite(x) for x in v)
    return ((d[0], 0.0, 0.0), (0.0, d[1], 0.0), (0.0, 0.0, d[2]))


def _fraction(v: float) -> float:
    if not 0.0 <= v < 1.0:
        raise ValueError(f"must be in [0, 1) (a fraction of the limit kept in reserve), got {v:g}")
    return v


def _robot_ref(v: Any) -> str | dict:
    if isinstance(v, dict):
        return v
    if isinstance(v, str):
        if not v or len(v) > 4096 or not v.isprintable():
            raise ValueError("must be a robot file path (1-4096 characters, no control characters)")
        return v
    raise ValueError(f"must be a robot file path or a robot mapping, got {_short(v)}")


def _short(v: Any, limit: int = 60) -> str:
    text = repr(v)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _name(v: Any) -> str:
    if not isinstance(v, str):
        raise ValueError(f"must be a string, got {_short(v)}")
    if not v.strip():
        raise ValueError("must not be empty")
    if len(v) > LIMITS["name_chars"]:
        raise ValueError(f"must have at most {LIMITS['name_chars']} characters, got {len(v)}")
    if not v.isprintable():
        raise ValueError("must not contain control characters (newline, NUL, ...)")
    return v


def _pose(v: Any) -> tuple[float, ...]:
    pose = _vector(6)(v)
    lim_p, lim_a = LIMITS["position_mm"], LIMITS["angle_rad"]
    if max(abs(x) for x in pose[:3]) > lim_p or max(abs(a) for a in pose[3:]) > lim_a:
        raise ValueError(
            f"must be within +-{lim_p:g} mm and +-{lim_a:.4g} rad (mm and rad: check the "
            f"units), got {list(pose)}"
        )
    return pose


def _above(limit: float, unit: str = "", strict: bool = True):
    """An after-validator: every value (a number or a tuple of them) above ``limit``."""
    sign = ">" if strict else ">="

    def check(v):
        worst = min(v) if isinstance(v, tuple) else v
        if worst < limit or (strict and worst == limit):
            raise ValueError(f"must be {sign} {limit:g}{unit}, got {worst:g}")
        return v

    return AfterValidator(check)


def _count(n: int, what: str):
    def check(v):
        if len(v) != n:
            raise ValueError(f"must have {n} {what}, got {len(v)}")
        return v

    return AfterValidator(check)


Finite = Annotated[float, BeforeValidator(_finite)]
Positive = Annotated[float, BeforeValidator(_finite), _above(0.0)]
PositiveMM = Annotated[float, BeforeValidator(_finite), _above(0.0, " mm")]
NonNegative = Annotated[float, BeforeValidator(_finite), _above(0.0, strict=False)]
NonNegativeMM = Annotated[float, BeforeValidator(_finite), _above(0.0, " mm", strict=False)]
Vec3 = Annotated[tuple[float, ...], BeforeValidator(_vector(3))]
Pose = Annotated[tuple[float, ...], BeforeValidator(_pose)]
Name = Annotated[str, BeforeValidator(_name)]
Nine = Annotated[tuple[float, ...], BeforeValidator(_one_or_nine)]
PositiveNine = Annotated[tuple[float, ...], BeforeValidator(_one_or_nine), _above(0.0)]
Three = Annotated[tuple[float, ...], BeforeValidator(_scalar_or_three)]
Six = Annotated[tuple[float, ...], BeforeValidator(_vector(6))]
Fraction = Annotated[float, BeforeValidator(_finite), AfterValidator(_fraction)]
#: kg mm^2, 3x3 rows (three values: the diagonal)
Inertia = Annotated[tuple[tuple[float, ...], ...], BeforeValidator(_inertia_entries)]


def _auto_or_bool(v: Any):
    if v is True or v is False or v == "auto":
        return v
    raise ValueError(f"must be true, false or auto, got {_short(v)}")


def _ordered_pair(v: tuple[float, ...]) -> tuple[float, ...]:
    if v[0] >= v[1]:
        raise ValueError(f"min >= max ({v[0]} >= {v[1]})")
    if v[0] < 0.0 or v[1] > 1.0:
        raise ValueError(f"must lie within [0, 1] (the split factor's range), got {list(v)}")
    return v
