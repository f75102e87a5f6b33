"""A batch's jobs: each problem file loaded and validated on the client into a
:class:`BatchJob` (plain, picklable data, named uniquely), and :func:`run_problem`, which
runs one on a worker and returns its rows of ``results.csv`` (times in s) as a
:class:`ProblemOutcome`; a failure is a row, never an exception."""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from hybrid_opt.errors import InputError
from hybrid_opt.outputs import slug
from hybrid_opt.runs._batch_csv import RESULT_COLUMNS, RESULTS, SUMMARY, TIMED, TIMING_OFF

__all__ = ["BatchJob", "ProblemOutcome", "prepare_jobs", "run_problem"]

_RESERVED = frozenset({RESULTS.lower(), SUMMARY.lower()})
_NAME_LEN = 60  # room for a "-NNN" suffix within slug's 64


@dataclass(frozen=True)
class BatchJob:
    """One problem of a batch, as shipped to a worker (plain, picklable data).

    Attributes
    ----------
    name : str
        Its unique, safe name in the batch (its output folder's name).
    source : str
        The problem file, absolute.
    data : dict or None
        The file's mapping with the robot file inlined; None when it did not load.
    error : str
        The loader's one-line message when it did not load, else ``""``.
    methods : tuple of str
        Method names (``all`` allowed), as for ``solve``.
    timing : bool
        Time certified paths with TOPP-RA.
    plots : bool
        Write the figures.
    out : str
        The problem's output folder, absolute (``DIR/<name>``).
    """

    name: str
    source: str
    data: dict | None
    error: str
    methods: tuple[str, ...]
    timing: bool
    plots: bool
    out: str


@dataclass(frozen=True)
class ProblemOutcome:
    """What a worker returns for one problem: its rows of ``results.csv``.

    Attributes
    ----------
    name, source : str
    rows : tuple of dict
        One per method (or one ``input_error`` / ``error`` row), keys :data:`RESULT_COLUMNS`;
        ``timing`` is ``timed``, why not (``not timed: ...``) or ``not asked (--no-timing)``.
    verdict : {"certified", "not_certified", "input_error", "error"}
        ``certified`` when any method's path is certified.
    wall_s : float
        Time on the worker, s.
    cpu_s : float
        CPU time of the worker process for it, s (below ``wall_s`` on a busy machine).
    """

    name: str
    source: str
    rows: tuple[dict, ...]
    verdict: str
    wall_s: float
    cpu_s: float = 0.0


def _one_line(text: str, limit: int = 500) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _error_row(name: str, source: str, status: str, reason: str, wall_s: float) -> dict:
    row = dict.fromkeys(RESULT_COLUMNS)
    row.update(
        name=name,
        source=source,
        method="-",
        status=status,
        certified=False,
        reason=_one_line(reason),
        wall_s=wall_s,
    )
    return row


def _outcome_of_error(job: BatchJob, status: str, reason: str, wall_s: float) -> ProblemOutcome:
    row = _error_row(job.name, job.source, status, reason, wall_s)
    return ProblemOutcome(job.name, job.source, (row,), status, wall_s)


def _inline_robot(path: Path, data: dict) -> dict:
    """The problem mapping with a robot file reference replaced by the robot's mapping."""
    from hybrid_opt.problem import load_yaml_file

    robot = data.get("robot")
    if isinstance(robot, str):
        rp = Path(robot)
        if not rp.is_absolute():
            rp = path.resolve().parent / rp
        data = {**data, "robot": load_yaml_file(rp)}
    return data


def _load(path: Path):
    """A task (``waypoints:``, :mod:`hybrid_opt.problem`) or a problem, validated."""
    try:
        from hybrid_opt.problem import load_task
    except ImportError:  # a tree without tasks: problem files only
        from hybrid_opt.problem import load_problem

        return load_problem(path)
    return load_task(path)


def _summaries(job: BatchJob) -> dict[str, dict]:
    """Run a job's problem (or task) through the pipeline; its summaries by method."""
    from hybrid_opt.runs import _pipeline as pipeline

    base_dir = Path(job.source).parent  # a task's waypoint files are found beside it
    methods = list(job.methods)
    try:
        from hybrid_opt.problem import task_from_dict
    except ImportError:
        from hybrid_opt.problem import problem_from_dict

        problem = problem_from_dict(job.data, job.source, base_dir=base_dir)
        return pipeline.run(
            problem, methods, timing=job.timing, out=job.out, plots=job.plots
        ).summaries()
    task = task_from_dict(job.data, job.source, base_dir=base_dir)
    if task.is_single:
        return pipeline.run(
            task.segments[0], methods, timing=job.timing, out=job.out, plots=job.plots
        ).summaries()
    from hybrid_opt.runs._task_run import run_task

    return run_task(task, methods, timing=job.timing, out=job.out, plots=job.plots).summaries()


def _unique(base: str, taken: set[str]) -> str:
    name, k = base, 1
    while name.lower() in taken or name.lower() in _RESERVED:
        k += 1
        name = f"{base}-{k}"
    taken.add(name.lower())
    return name


def prepare_jobs(
    files: Sequence[Path],
    out: Path,
    methods: Sequence[str],
    *,
    timing: bool = True,
    plots: bool = True,
    names: dict[str, str] | None = None,
) -> list[BatchJob]:
    """Load and validate each file (as ``solve`` does) and make its job.

    Parameters
    ----------
    files : sequence of Path
    out : Path
        The batch folder; each problem writes into ``out / name``.
    methods, timing, plots
        As :class:`BatchJob`.
    names : dict, optional
        Names already given (absolute source -> name, from an earlier run's
        ``results.csv``): kept, and no other problem gets them.

    Returns
    -------
    list of BatchJob
        A file that does not load gives a job with its ``error`` (and no data). Names are
        ``slug(problem name)`` (the file's stem when it does not load), made unique with
        ``-2``, ``-3``... in input order, never ``results.csv`` or ``summary.json``.
    """
    from hybrid_opt.problem import load_yaml_file

    names = dict(names or {})
    taken = {n.lower() for n in names.values()}
    jobs = []
    out = Path(os.path.abspath(out))
    for path in files:
        source = os.path.abspath(path)
        data, error = None, ""
        try:
            base = _load(path).name
            data = _inline_robot(path, load_yaml_file(path))
        except InputError as exc:
            base, error = path.stem, _one_line(exc)
        except Exception as exc:  # a loader's bug: this file's row, not the batch's end
            base, error = path.stem, _one_line(f"internal error: {type(exc).__name__}: {exc}")
        name = names.get(source) or _unique(slug(base, _NAME_LEN), taken)
        jobs.append(
            BatchJob(
                name=name,
                source=source,
                data=data,
                error=error,
                methods=tuple(methods),
                timing=timing,
                plots=plots,
                out=str(out / name),
            )
        )
    return jobs


# --- the worker's side ------------------------------------------------------------------------


def _timing_cell(s: dict) -> str:
    """``results.csv``'s ``timing`` for a method's summary: :data:`TIMED`, why it is not
    timed (a task: the first segment without a profile, ``segment k: not timed: ...``), or
    :data:`TIMING_OFF` when timing was not asked for. A result that is not certified is not
    timed (a task whose segments are timed but whose legs jump at a stop, too)."""
    if s.get("duration_s") is not None:
        return TIMED if s.get("certified") else "not timed: the path is not certified"
    note = s.get("timing")
    if note is None:
        parts = s.get("segments") or ()
        k, part = next(
            ((k, p) for k, p in enumerate(parts) if p.get("duration_s") is None), (0, {})
        )
        note = part.get("timing") and f"segment {k}: {part['timing']}"
    return _one_line(note) if note else TIMING_OFF


def _method_row(name: str, source: str, method: str, s: dict, wall_s: float) -> dict:
    row = dict.fromkeys(RESULT_COLUMNS)
    row.update({k: s.get(k) for k in RESULT_COLUMNS if k in s})
    row.update(
        name=name,
        source=source,
        method=method,
        certified=bool(s.get("certified")),
        reason=_one_line(s.get("reason") or ""),
        timing=_timing_cell(s),
        wall_s=wall_s,
    )
    return row


def run_problem(job: BatchJob) -> ProblemOutcome:
    """Run one problem through the pipeline (on a worker) and return its rows.

    Never raises for a problem's own failure: bad data is an ``input_error`` row, any other
    exception an ``error`` row (``internal error: Type: message``). An interrupt
    (``KeyboardInterrupt``) is not caught.
    """
    t0, c0 = time.perf_counter(), time.process_time()
    if job.data is None:
        status = "error" if job.error.startswith("internal error:") else "input_error"
        return _outcome_of_error(job, status, job.error, 0.0)
    try:
        summaries = _summaries(job)
    except InputError as exc:
        return _outcome_of_error(job, "input_error", str(exc), time.perf_counter() - t0)
    except Exception as exc:  # a crash of one problem is its row; the batch goes on
        reason = f"internal error: {type(exc).__name__}: {exc}"
        return _outcome_of_error(job, "error", reason, time.perf_counter() - t0)
    wall = time.perf_counter() - t0
    rows = tuple(_method_row(job.name, job.source, m, s, wall) for m, s in summaries.items())
    verdict = "certified" if any(r["certified"] for r in rows) else "not_certified"
    return ProblemOutcome(job.name, job.source, rows, verdict, wall, time.process_time() - c0)
