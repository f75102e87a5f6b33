"""Verify a task's file: each segment's rows checked as a file of the segment's own problem,
and the stops between them.

A task's CSV has a ``segment`` column first (docs/tasks.md). Its rows are split by segment;
each part goes through the checks of a single problem's file (:mod:`._verifier_path`,
:mod:`._verifier_profile`) against ``task.segments[k]``, with its rows numbered as in the
file and its check names prefixed ``segment k: ``. A profile's segment k > 0 starts with the
last row of segment k - 1 (the robot at rest at their stop, taken as u = 0 of segment k), so
the step from the stop into the segment is checked like any other, and its rows are on the
one clock of the task from that row's tick. A path's segments must meet at their stops: the
legs of segment k's last row and segment k + 1's first within the CSV's printing precision.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from hybrid_opt.errors import InputError
from hybrid_opt.runs._verifier_curve import _planned_curve, _summary_entry
from hybrid_opt.runs._verifier_log import _above, _Log, _Where
from hybrid_opt.runs._verifier_path import _verify_path
from hybrid_opt.runs._verifier_profile import _verify_profile
from hybrid_opt.runs._verifier_table import LEGS, Table, read_table

if TYPE_CHECKING:
    from pathlib import Path

__all__: list[str] = []  # the verification's own helpers, nothing public

#: how far the legs of two segments may be apart at their stop beyond the CSV's quanta, mm
STOP_TOL_MM = 1e-6


def _segments(table: Table, count: int) -> list[np.ndarray]:
    """Each segment's rows (indices into the file), checked: integers 0 .. count - 1, in
    order, each present."""
    seg = table.values["segment"]
    file = table.file
    whole = np.rint(seg)
    bad = np.flatnonzero((whole != seg) | (whole < 0) | (whole >= count))
    if bad.size:
        r = int(bad[0])
        raise InputError(
            f"{file}: row {r} (line {r + 2}), column segment: {seg[r]:g} is not a segment of "
            f"this task (0 .. {count - 1})"
        )
    back = np.flatnonzero(np.diff(whole) < 0)
    if back.size:
        r = int(back[0]) + 1
        raise InputError(f"{file}: row {r} (line {r + 2}), column segment: goes back")
    parts = [np.flatnonzero(whole == k) for k in range(count)]
    missing = [k for k, rows in enumerate(parts) if rows.size == 0]
    if missing:
        raise InputError(f"{file}: no rows of segment {missing[0]} (column segment)")
    return parts


def verify_task_file(task, file: Path, log: _Log, factor: int, path_csv, method) -> Table:
    """Check a task's path or profile CSV against ``task``; returns the file's table.

    ``path_csv`` (a profile's planned path: the task's ``<method>_path.csv``, by default
    beside it) and the ``summary.json`` beside that give each segment's planned curve.
    """
    table = read_table(file, task=True)
    if table.ignored:
        log.note(f"columns of neither layout, not checked: {', '.join(table.ignored[:8])}")
    parts = _segments(table, len(task.segments))
    if table.kind == "path":
        entries = _entries(file.parent, method, len(parts), log)
        for k, rows in enumerate(parts):
            problem = task.segments[k]
            sub = table.take(rows)
            log.scope(int(rows[0]), f"{task.segment_label(k)}: ")
            planned = None
            if method and entries is not None:
                planned = _planned_curve(problem, method, sub, entries[k], False, log)
            _verify_path(problem, sub, log, factor, planned)
        log.scope(0, "")
        _stops_met(log, task, table, parts)
        return table
    beside = _beside(file, path_csv, method)
    path_parts = entries = None
    if beside is not None:
        try:
            path_rows = read_table(beside, task=True)
            path_parts = _segments(path_rows, len(parts))
            entries = _entries(beside.parent, method, len(parts), log)
        except InputError as exc:
            log.note(f"the planned path is not read ({exc}): no pose error")
            path_parts = None
    else:
        log.note("no planned path CSV beside the profile: no pose error")
    rate = task.segments[0].timing.rate_hz
    for k, rows in enumerate(parts):
        if k:  # from the stop: the previous segment's last row, at u = 0 of this one
            rows = np.r_[parts[k - 1][-1], rows]
        sub = table.take(rows)
        if k:
            sub.values["u"][0] = 0.0
        log.scope(int(rows[0]), f"{task.segment_label(k)}: ")
        planned = None
        if path_parts is not None:
            planned = (path_rows.take(path_parts[k]), None if entries is None else entries[k])
        first_tick = int(np.rint(sub.values["t"][0] * rate))
        _verify_profile(
            task.segments[k], sub, log, factor, None, method, first_tick=first_tick,
            planned=planned,
        )  # fmt: skip
    log.scope(0, "")
    return table


def _beside(file: Path, path_csv, method) -> Path | None:
    from pathlib import Path

    if path_csv is not None:
        return Path(path_csv)
    if method:
        candidate = file.with_name(f"{method}_path.csv")
        return candidate if candidate.is_file() else None
    return None


def _entries(directory: Path, method, count: int, log: _Log) -> list | None:
    """Each segment's ``summary.json`` entry of ``method`` (the task's ``segments``), or
    None."""
    entry = _summary_entry(directory, method, log) if method else None
    if entry is None:
        return None
    parts = entry.get("segments")
    if not isinstance(parts, list) or len(parts) != count:
        log.note(f"{directory / 'summary.json'} does not describe this task's segments: not used")
        return None
    return [p if isinstance(p, dict) else None for p in parts]


def _stops_met(log: _Log, task, table: Table, parts: list[np.ndarray]) -> None:
    """The segments of a path meet at their stops: no step of the legs there."""
    if len(parts) < 2:
        return
    last = np.array([p[-1] for p in parts[:-1]])
    first = np.array([p[0] for p in parts[1:]])
    legs, q = table.stack(LEGS), table.q(LEGS)
    jump = np.abs(legs[first] - legs[last])
    tol = q[first] + q[last] + STOP_TOL_MM
    u = table.values["u"]
    where = _Where(last.astype(float) + 0.5, last, None, u[last], 1)
    measure = _above(
        "stop_jump",
        jump,
        np.zeros(9),
        tol,
        lambda i, v, lim: f"leg {i} steps {v:.6g} mm at the stop into the next segment",
    )
    log.record(
        f"segments meet at their stops (legs within {STOP_TOL_MM:g} mm and the printing)",
        where,
        [measure],
    )
