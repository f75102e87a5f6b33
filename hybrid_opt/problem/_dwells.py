"""The dwells of a task (s at each stop), checked before anything is allocated: each finite
and >= 0, and all of them together held for at most :data:`LIMITS` ``["profile_rows"]``
control periods (a task's profile holds each dwell for whole periods of ``timing.rate_hz``,
and its rows are allocated at once)."""

from __future__ import annotations

import math
import numbers

from hybrid_opt.errors import ProblemFileError
from hybrid_opt.problem._fields import LIMITS

__all__ = ["check_dwells"]


def check_dwells(dwells, rate_hz: float, source: str, fields: list[str]) -> tuple[float, ...]:
    """The dwells as floats, refused with the field of the first one that breaks a limit.

    Parameters
    ----------
    dwells : sequence of float
        Dwell at each stop, s.
    rate_hz : float
        The control rate, Hz (a validated ``timing.rate_hz``).
    source : str
        The file (or ``"Task"``) for the message.
    fields : list of str
        The field of each dwell (``waypoints[3].dwell``), as long as ``dwells``.

    Raises
    ------
    ProblemFileError
        A dwell that is not a finite number >= 0 s, or the dwells' control periods (each
        rounded up) over the row limit, counted up to the dwell that crosses it.
    """
    limit = LIMITS["profile_rows"]
    out, rows = [], 0.0
    for field, d in zip(fields, dwells, strict=True):
        if isinstance(d, bool) or not isinstance(d, numbers.Real) or not 0.0 <= d < math.inf:
            raise ProblemFileError(source, field, f"must be a finite number >= 0 s, got {d!r}")
        periods = float(d) * rate_hz  # may be inf (1e308 s at 10 kHz): no int of it
        rows += math.ceil(periods) if periods <= limit else periods
        if rows > limit:
            raise ProblemFileError(
                source,
                field,
                f"the dwells up to here hold {_count(rows)} control periods at {rate_hz:g} Hz: "
                f"over the profile's limit of {limit:,} rows (a dwell is in s)",
            )
        out.append(float(d))
    return tuple(out)


def _count(rows: float) -> str:
    """``10,000,000`` or, beyond what digits say at a glance, ``1e+303``."""
    return f"{rows:,.0f}" if rows < 1e12 else f"{rows:.3g}"
