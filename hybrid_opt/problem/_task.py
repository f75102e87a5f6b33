"""Tasks: a sequence of waypoints planned, certified and timed as one motion.

A task file is a problem file with ``waypoints:`` in place of ``start``/``goal``: a list of
at least two entries, each a pose ``[x, y, z, alpha, beta, gamma]`` (mm, rad) or a mapping
``{pose: [...], stop: true|false, dwell: s}`` (``stop`` defaults to true, ``dwell`` to 0 s;
the first and last always stop), or ``{csv: file.csv}`` with columns
``x,y,z,alpha,beta,gamma[,stop,dwell]``. Every other field applies to every segment.

Each stop-to-stop stretch is a *segment*: a :class:`~hybrid_opt.problem.Problem` from one
stop to the next through the pass-through waypoints between them (``Problem.via``), whose
nominal path (:mod:`hybrid_opt.paths._waypoints`) passes through them with continuous velocity and
acceleration. ``samples`` is per segment, raised where needed so that every waypoint is a
sample (``(samples - 1)`` a multiple of the segment's pieces).
"""

from __future__ import annotations

import csv
import io
import itertools
import math
import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

from pydantic import BeforeValidator

from hybrid_opt.errors import ProblemFileError
from hybrid_opt.problem._dwells import check_dwells
from hybrid_opt.problem._fields import NonNegative, Pose
from hybrid_opt.problem._loading import problem_from_dict
from hybrid_opt.problem._messages import _validate
from hybrid_opt.problem._specs import _Strict
from hybrid_opt.problem._validated import Problem
from hybrid_opt.problem._yaml import load_yaml_file
from hybrid_opt.problem._yaml_bytes import _decode, _read_bytes
from hybrid_opt.problem._yaml_refusal import _display_path, _Refused

__all__ = ["Task", "Waypoint", "load_task", "task_from_dict"]


def _entry(v: Any):
    if isinstance(v, list | tuple):
        return {"pose": v}
    return v


class Waypoint(_Strict):
    """One waypoint: a pose (mm, rad), whether the robot stops there, and how long, s."""

    pose: Pose
    stop: bool = True
    dwell: NonNegative = 0.0


WaypointEntry = Annotated[Waypoint, BeforeValidator(_entry)]


@dataclass(frozen=True, eq=False)
class Task:
    """A task: its segments (stop to stop) and the dwell at each stop.

    Attributes
    ----------
    name : str
    segments : tuple of Problem
        Segment k runs from stop k to stop k + 1 through its pass-through waypoints.
    dwells : tuple of float
        Dwell at each stop, s (one more than there are segments).
    waypoints : tuple of Waypoint
    source : str
    """

    name: str
    segments: tuple[Problem, ...]
    dwells: tuple[float, ...]
    waypoints: tuple[Waypoint, ...]
    source: str = "<inline>"

    def __post_init__(self):
        """Check a task built by hand as a file's: segments are Problems, one dwell per stop,
        the dwells within the row limit (:func:`~hybrid_opt.problem._dwells.check_dwells`).

        Raises
        ------
        ProblemFileError
            The message names ``segments``, ``dwells`` or the waypoint's ``dwell``.
        """
        label = "Task" if self.source == "<inline>" else self.source
        segments = self.segments
        if (
            not isinstance(segments, tuple | list)
            or not segments
            or not all(isinstance(s, Problem) for s in segments)
        ):
            raise ProblemFileError(label, "segments", "must be a non-empty tuple of Problem")
        object.__setattr__(self, "segments", tuple(segments))
        dwells = self.dwells
        if not isinstance(dwells, tuple | list) or len(dwells) != len(segments) + 1:
            raise ProblemFileError(
                label, "dwells", f"must be {len(segments) + 1} numbers (one per stop), s"
            )
        stops = [i for i, w in enumerate(self.waypoints) if getattr(w, "stop", False)]
        if len(stops) == len(dwells):
            fields = [f"waypoints[{i}].dwell" for i in stops]
        else:
            fields = [f"dwells[{k}]" for k in range(len(dwells))]
        rate = segments[0].timing.rate_hz
        object.__setattr__(self, "dwells", check_dwells(dwells, rate, label, fields))

    @property
    def robot(self):
        return self.segments[0].robot

    @property
    def is_single(self) -> bool:
        """One segment, no dwell: the same as a problem from start to goal."""
        return len(self.segments) == 1 and not any(self.dwells)

    def segment_label(self, k: int) -> str:
        """``segment 1 (waypoints 2 -> 4)``: a segment and the waypoints (0-based) it joins."""
        stops = [i for i, w in enumerate(self.waypoints) if w.stop]
        return f"segment {k} (waypoints {stops[k]} -> {stops[k + 1]})"


#: the largest waypoint CSV file, bytes, and its longest field, characters (a number)
CSV_MAX_BYTES, CSV_MAX_FIELD = 10 * 2**20, 1000
MAX_WAYPOINTS = 1000


def _csv_text(source: str, file: str, base_dir: Path | None) -> str:
    """The text of a waypoint CSV file: a regular file (a FIFO or a device is refused
    before it is opened for reading, so nothing blocks), at most :data:`CSV_MAX_BYTES`,
    UTF-8."""
    shown = _display_path(file)
    field = "waypoints.csv"
    if "\x00" in file:
        raise ProblemFileError(source, field, f"{shown}: the file name contains a NUL character")
    path = Path(file)
    if not path.is_absolute():
        try:
            path = (base_dir or Path.cwd()) / path
        except FileNotFoundError:
            raise ProblemFileError(
                source, field, f"{shown}: a relative path, and the working folder was removed"
            ) from None
    try:
        return _decode(_read_bytes(os.fspath(path), CSV_MAX_BYTES))
    except _Refused as exc:
        raise ProblemFileError(source, field, f"{shown}: {exc.message}") from None


def _csv_rows(source: str, file: str, text: str) -> Iterator[tuple[int, list[str]]]:
    """The rows of a waypoint CSV file with the line each starts on (1 for the header);
    refuses a field over :data:`CSV_MAX_FIELD` characters and more than
    :data:`MAX_WAYPOINTS` waypoints without reading on."""
    shown = _display_path(file)
    reader = csv.reader(io.StringIO(text, newline=""))
    line, count = 1, 0
    while True:
        try:
            row = next(reader)
        except StopIteration:
            return
        except csv.Error as exc:  # a field over the csv module's own limit, a stray quote
            reason = str(exc).split(" (", 1)[0]
            raise ProblemFileError(
                source, "waypoints.csv", f"{shown} line {line}: not CSV ({reason})"
            ) from None
        long = next((k for k, v in enumerate(row) if len(v) > CSV_MAX_FIELD), None)
        if long is not None:
            raise ProblemFileError(
                source,
                "waypoints.csv",
                f"{shown} line {line}, field {long + 1}: over {CSV_MAX_FIELD} characters",
            )
        count += 1
        if count > MAX_WAYPOINTS + 1:  # the header and the waypoints
            raise ProblemFileError(
                source, "waypoints", f"{shown}: more than {MAX_WAYPOINTS} waypoints"
            )
        yield line, row
        line = reader.line_num + 1


def _read_csv(source: str, file: str, base_dir: Path | None) -> list[dict]:
    field = "waypoints.csv"
    text = _csv_text(source, file, base_dir)
    file = _display_path(file)
    rows = _csv_rows(source, file, text)
    first = next(rows, None)
    if first is None:
        raise ProblemFileError(source, field, f"{file}: empty")
    head = [h.strip() for h in first[1]]
    pose_cols = ["x", "y", "z", "alpha", "beta", "gamma"]
    if head[:6] != pose_cols or any(h not in ("stop", "dwell") for h in head[6:]):
        raise ProblemFileError(
            source, field, f"{file}: header must be x,y,z,alpha,beta,gamma[,stop,dwell]"
        )
    out = []
    for i, (number, row) in enumerate(rows):
        where = f"{file} line {number}"
        if len(row) != len(head):
            raise ProblemFileError(
                source,
                f"waypoints[{i}]",
                f"{where}: {len(row)} values, the header has {len(head)} ({','.join(head)})",
            )
        pose = []
        for name, value in zip(pose_cols, row[:6], strict=True):
            try:
                pose.append(float(value))
            except ValueError:
                raise ProblemFileError(
                    source,
                    f"waypoints[{i}].pose",
                    f"{where}, column {name}: {value.strip()[:40]!r} is not a number",
                ) from None
        entry: dict = {"pose": pose}
        for name, value in zip(head[6:], row[6:], strict=True):
            value = value.strip()
            shown = f"{where}, column {name}: {value[:40]!r}"
            if name == "stop":
                if value.lower() not in ("true", "false", "1", "0"):
                    raise ProblemFileError(
                        source, f"waypoints[{i}].stop", f"{shown} must be true or false"
                    )
                entry["stop"] = value.lower() in ("true", "1")
            else:
                try:
                    entry["dwell"] = float(value)
                except ValueError:
                    raise ProblemFileError(
                        source, f"waypoints[{i}].dwell", f"{shown} is not a number"
                    ) from None
        out.append(entry)
    return out


def _waypoints(data: Any, source: str, base_dir: Path | None) -> list[Waypoint]:
    if isinstance(data, dict) and set(data) == {"csv"} and isinstance(data["csv"], str):
        data = _read_csv(source, data["csv"], base_dir)
    if not isinstance(data, list):
        raise ProblemFileError(
            source, "waypoints", "must be a list of poses or {pose, stop, dwell}, or {csv: file}"
        )
    if len(data) < 2:
        raise ProblemFileError(source, "waypoints", f"needs at least 2 waypoints, got {len(data)}")
    if len(data) > MAX_WAYPOINTS:
        raise ProblemFileError(
            source, "waypoints", f"at most {MAX_WAYPOINTS} waypoints, got {len(data)}"
        )
    out = []
    for i, entry in enumerate(data):
        out.append(_validate(Waypoint, _entry(entry), source, f"waypoints[{i}]."))
    for i in (0, len(out) - 1):
        if not out[i].stop:
            raise ProblemFileError(source, f"waypoints[{i}].stop", "the first and last stop")
    for i, w in enumerate(out):
        if not w.stop and w.dwell > 0:
            raise ProblemFileError(source, f"waypoints[{i}].dwell", "a dwell needs stop: true")
        if i and w.pose == out[i - 1].pose:
            raise ProblemFileError(
                source, f"waypoints[{i}].pose", "equals the waypoint before it (a zero move)"
            )
    return out


def task_from_dict(data: dict, source: str = "<inline>", base_dir: Path | None = None) -> Task:
    """Validate a problem or task mapping and build the :class:`Task` (a problem with start
    and goal is a task of one segment)."""
    if "waypoints" not in data:
        problem = problem_from_dict(data, source, base_dir)
        wps = (Waypoint(pose=tuple(problem.start)), Waypoint(pose=tuple(problem.goal)))
        return Task(problem.name, (problem,), (0.0, 0.0), wps, source)
    for key in ("start", "goal"):
        if key in data:
            raise ProblemFileError(
                source, key, "a task file gives waypoints instead of start and goal, not both"
            )
    wps = _waypoints(data["waypoints"], source, base_dir)
    rest = {k: v for k, v in data.items() if k != "waypoints"}
    rest["start"], rest["goal"] = list(wps[0].pose), list(wps[-1].pose)
    base = problem_from_dict(rest, source, base_dir)
    stops = [i for i, w in enumerate(wps) if w.stop]
    segments = []
    for k, (a, b) in enumerate(itertools.pairwise(stops)):
        pieces = b - a
        samples = base.samples
        if (samples - 1) % pieces:
            samples = math.ceil((samples - 1) / pieces) * pieces + 1
        try:
            seg = base.replace(
                name=f"{base.name}.segment{k}",
                start=list(wps[a].pose),
                goal=list(wps[b].pose),
                via=tuple(wps[j].pose for j in range(a + 1, b)),
                samples=samples,
            )
        except ProblemFileError as exc:
            raise ProblemFileError(source, f"waypoints[{a}:{b + 1}]", exc.message) from None
        segments.append(seg)
    dwells = tuple(float(wps[i].dwell) for i in stops)
    return Task(base.name, tuple(segments), dwells, tuple(wps), source)


def load_task(path: str | Path) -> Task:
    """Load and validate a task (or problem) YAML file.

    Raises
    ------
    ProblemFileError
        Bad input; the one-line message names the file and the field
        (``waypoints[3].pose``).
    """
    path = Path(path)
    data = load_yaml_file(path)
    return task_from_dict(data, str(path), base_dir=path.resolve().parent)
