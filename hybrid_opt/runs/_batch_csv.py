"""A batch's ``results.csv``: its columns (lengths mm, times s), the text of its rows,
an append that keeps whole problems (one ``write`` under ``flock``, then ``fsync``), and
reading it back, typed, with rows grouped by problem and a problem's verdict."""

from __future__ import annotations

import csv
import fcntl
import io
import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from hybrid_opt.errors import InputError
from hybrid_opt.outputs import shown
from hybrid_opt.problem import read_regular_file

__all__ = [
    "ERROR_STATUSES",
    "RESULTS",
    "RESULT_COLUMNS",
    "SUMMARY",
    "TIMED",
    "TIMING_OFF",
    "read_results",
]

#: the columns of ``results.csv``, one row per problem and method (mm, s)
RESULT_COLUMNS = (
    "name",
    "source",
    "method",
    "status",
    "certified",
    "reason",
    "min_stroke_margin",
    "min_det_hex_ratio",
    "min_det_tri_ratio",
    "max_offset",
    "solve_time_s",
    "duration_s",
    "timing",
    "delta_mode",
    "wall_s",
)
#: columns a ``results.csv`` may lack (their cells read as None): ``--resume`` continues a
#: batch whose file was written without them
OPTIONAL_COLUMNS = frozenset({"timing"})
#: the ``timing`` cell of a row with a profile, and of a row run with ``--no-timing``;
#: otherwise the cell is why the row is not timed (``not timed: ...``, one line), and empty
#: for a problem that did not run (``input_error``, ``error``)
TIMED, TIMING_OFF = "timed", "not asked (--no-timing)"
#: statuses of a problem that did not run; ``--resume`` runs such problems again
ERROR_STATUSES = frozenset({"input_error", "error"})
RESULTS, SUMMARY = "results.csv", "summary.json"
#: the largest ``results.csv`` read back, bytes (about a million rows)
MAX_RESULTS_BYTES = 1 << 30


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def _csv_text(rows: Iterable[dict], header: bool = False) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    if header:
        w.writerow(RESULT_COLUMNS)
    for r in rows:
        w.writerow([_cell(r.get(c)) for c in RESULT_COLUMNS])
    return buf.getvalue()


def _append(path: Path, rows: Sequence[dict]) -> None:
    """Append one problem's rows: one ``write`` under an exclusive ``flock``, then fsync."""
    data = _csv_text(rows).encode("utf-8")
    flags = os.O_WRONLY | os.O_APPEND | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC
    fd = os.open(path, flags, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        view = memoryview(data)
        while view:
            view = view[os.write(fd, view) :]
        os.fsync(fd)
    finally:
        os.close(fd)


def _parse_cell(column: str, text: str) -> Any:
    if text == "":
        return None
    if column == "certified":
        return text == "true"
    if column in {"name", "source", "method", "status", "reason", "timing", "delta_mode"}:
        return text
    try:
        return float(text)
    except ValueError:
        return text


def read_results(path: str | Path) -> list[dict]:
    """The rows of a batch's ``results.csv`` (typed: floats, bools, None for empty).

    A last line without its newline (a write cut short by a power loss) is dropped. A
    file without a column of :data:`OPTIONAL_COLUMNS` is read with that column None.

    Raises
    ------
    InputError
        The file is not a regular file (a FIFO, a device: refused before reading, so
        nothing blocks), is over :data:`MAX_RESULTS_BYTES`, is not UTF-8, or is not a
        ``results.csv`` of ``hybrid-opt batch`` (another header).
    """
    path = Path(path)
    try:
        text = read_regular_file(path, MAX_RESULTS_BYTES, shown(path)).decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputError(f"{shown(path)}: not UTF-8 text (byte offset {exc.start})") from None
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    reader = csv.reader(io.StringIO(text))
    header = next(reader, None)
    if header is None:
        return []
    present = tuple(c for c in RESULT_COLUMNS if c in header or c not in OPTIONAL_COLUMNS)
    if tuple(header) != present:
        raise InputError(
            f"{path}: not the results.csv of a batch (columns {', '.join(header)[:120]})"
        )
    return [
        {
            **dict.fromkeys(RESULT_COLUMNS),
            **{c: _parse_cell(c, v) for c, v in zip(present, line, strict=True)},
        }
        for line in reader
        if len(line) == len(present)
    ]


def _by_problem(rows: Iterable[dict]) -> dict[str, list[dict]]:
    out: dict[str, list[dict]] = {}
    for r in rows:
        out.setdefault(r["source"], []).append(r)
    return out


def _verdict(rows: Sequence[dict]) -> str:
    for status in ("error", "input_error"):
        if any(r["status"] == status for r in rows):
            return status
    return "certified" if any(r["certified"] for r in rows) else "not_certified"


def _untimed(rows: Sequence[dict]) -> bool:
    """A certified problem none of whose certified rows is timed, though timing was asked
    for (some certified row's ``timing`` says why it is not)."""
    certified = [r for r in rows if r["certified"]]
    if not certified or any(r.get("timing") == TIMED for r in certified):
        return False
    return any(r.get("timing") not in (None, TIMING_OFF) for r in certified)
