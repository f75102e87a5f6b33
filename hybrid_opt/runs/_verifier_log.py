"""The record of one verification: the points a check evaluates (:class:`_Where`), a
measure over them (:class:`_Measure`, built by :func:`_above` and :func:`_below`), and the
log of the checks, their earliest failure and the notes (:class:`_Log`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from hybrid_opt.runs._verifier_report import VerifyCheck, VerifyFailure

__all__: list[str] = []  # the verification's own helpers, nothing public


@dataclass(frozen=True)
class _Where:
    """The points of a check: their place along the file, first row, t and u, and labels."""

    position: np.ndarray
    row: np.ndarray
    t: np.ndarray | None
    u: np.ndarray
    span: int = 0  # 0: at rows; 1: between rows k and k + 1; n: rows k .. k + n

    @classmethod
    def rows(cls, u, t=None) -> _Where:
        n = len(u)
        return cls(np.arange(n, dtype=float), np.arange(n), t, np.asarray(u), 0)

    @classmethod
    def windows(cls, u, t, span: int, centre: float) -> _Where:
        """Windows of ``span + 1`` rows, each placed at its first row plus ``centre``."""
        n = len(u) - span
        row = np.arange(n)
        mid = row + centre
        lo = np.floor(mid).astype(int)
        w = mid - lo
        hi = np.minimum(lo + 1, len(u) - 1)
        uu = (1 - w) * u[lo] + w * u[hi]
        tt = None if t is None else (1 - w) * t[lo] + w * t[hi]
        return cls(mid, row, tt, uu, span)

    @classmethod
    def gaps(cls, u, t, factor: int) -> _Where:
        """``factor - 1`` points inside each gap between rows."""
        n = len(u) - 1
        w = np.arange(1, factor) / factor
        row = np.repeat(np.arange(n), len(w))
        ww = np.tile(w, n)
        uu = (1 - ww) * u[row] + ww * u[row + 1]
        tt = None if t is None else (1 - ww) * t[row] + ww * t[row + 1]
        return cls(row + ww, row, tt, uu, 1)

    def label(self, i: int) -> str:
        r = int(self.row[i])
        if self.span == 0:
            where = f"row {r}"
        elif self.span == 1:
            where = f"between rows {r} and {r + 1}"
        else:
            where = f"rows {r}..{r + self.span}"
        at = [] if self.t is None else [f"t = {self.t[i]:.6g} s"]
        return f"{where} ({', '.join([*at, f'u = {self.u[i]:.6g}'])})"


@dataclass
class _Measure:
    """A measure over the points of a check: ``bad`` and ``excess`` (N, C), the values and
    limits, and how one failure reads."""

    name: str
    bad: np.ndarray
    excess: np.ndarray
    value: np.ndarray
    limit: np.ndarray
    what: Callable[[int, float, float], str]
    legs: bool = True  # column c is leg (joint, pair) c + 1; else a pose coordinate or none


class _Log:
    """The checks of one verification, their earliest failures and the notes."""

    def __init__(self):
        self.checks: list[VerifyCheck] = []
        self.failures: list[tuple[float, int, VerifyFailure]] = []
        self.notes: list[str] = []
        #: a task's segment under check: its first row in the file and its label
        self.offset = 0
        self.prefix = ""

    def scope(self, offset: int, prefix: str) -> None:
        """The checks that follow are of a part of the file (a task's segment): their rows
        start at row ``offset`` of the file, and their names and notes with ``prefix``."""
        self.offset, self.prefix = offset, prefix

    def note(self, text: str) -> None:
        self.notes.append(self.prefix + text)

    def record(self, name: str, where: _Where, measures: list[_Measure], detail: str = ""):
        """Run a check: its points failing any measure, and its earliest failure (the worst
        measure and leg at that point)."""
        if self.offset:
            where = replace(
                where, position=where.position + self.offset, row=where.row + self.offset
            )
        name = self.prefix + name
        n = len(where.position)
        bad_any = np.zeros(n, dtype=bool)
        for m in measures:
            bad_any |= np.asarray(m.bad).reshape(n, -1).any(axis=1)
        failing = int(bad_any.sum())
        self.checks.append(VerifyCheck(name, n, failing, detail))
        if not failing:
            return
        first = float(where.position[bad_any].min())
        at = np.flatnonzero(bad_any & (where.position == first))[0]
        best = None
        for m in measures:
            bad = np.asarray(m.bad).reshape(n, -1)[at]
            if not bad.any():
                continue
            exc = np.where(bad, np.asarray(m.excess).reshape(n, -1)[at], -np.inf)
            c = int(np.argmax(exc))
            if best is None or exc[c] > best[0]:
                best = (exc[c], m, c)
        _, m, c = best
        value = float(np.asarray(m.value).reshape(n, -1)[at, c])
        limit = float(np.broadcast_to(m.limit, np.asarray(m.bad).reshape(n, -1).shape)[at, c])
        leg = c + 1 if m.legs else None  # ``what`` gets the column's number either way
        failure = VerifyFailure(
            row=int(where.row[at]),
            t=None if where.t is None else float(where.t[at]),
            u=float(where.u[at]),
            leg=leg,
            measure=m.name,
            value=value,
            limit=limit,
            message=f"{where.label(at)}: {m.what(c + 1, value, limit)} [{name}]",
            position=first,
        )
        self.failures.append((first, len(self.checks), failure))

    def first(self) -> VerifyFailure | None:
        return min(self.failures, key=lambda f: (f[0], f[1]))[2] if self.failures else None


def _above(name, values, limit, tol, what, legs=True) -> _Measure:
    """Values (N, C) above ``limit`` (C,) by more than ``tol`` (scalar or (N, C))."""
    values = np.atleast_2d(np.asarray(values, dtype=float))
    limit = np.asarray(limit, dtype=float)
    over = values - limit
    return _Measure(
        name, ~(over <= tol), over / np.maximum(np.abs(limit), 1e-300), values, limit, what, legs
    )


def _below(name, values, limit, tol, what, legs=True) -> _Measure:
    values = np.atleast_2d(np.asarray(values, dtype=float))
    limit = np.asarray(limit, dtype=float)
    under = limit - values
    return _Measure(
        name, ~(under <= tol), under / np.maximum(np.abs(limit), 1e-300), values, limit, what, legs
    )
