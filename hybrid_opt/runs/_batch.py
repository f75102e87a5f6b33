"""Many problems at once: ``hybrid-opt batch`` on Dask (or in this process).

Each problem goes through :func:`hybrid_opt.runs.run`, exactly as ``hybrid-opt solve``
(same planners, certification, timing and files, under ``DIR/<name>/``); a task file
(``waypoints:``) through :func:`hybrid_opt.runs.run_task`, as ``solve`` does. The
client (the process that runs :func:`run_batch`) reads and validates every input, then
ships plain data to the workers: a :class:`BatchJob` holding the problem file's mapping
with its robot file inlined, never a CasADi object.
Each worker process keeps the optimal planner's NLPs in its module-level cache
(:mod:`hybrid_opt.planners._optimal_nlp`), so problems of one structure are built once per
worker, as in ``solve``.

Results stream back as they finish (``distributed.as_completed``); the client appends each
problem's rows to ``DIR/results.csv`` (one ``write`` under ``flock``, then ``fsync``), so an
interrupted batch keeps what finished and ``--resume`` skips it. ``DIR/summary.json`` is
rebuilt from ``results.csv`` at the end (atomically: a temporary file renamed).

Failures are data: a file that does not load is a row with status ``input_error`` and the
loader's one-line message; a problem that raises, or whose worker dies, is a row with
status ``error`` (``internal error: Type: message``). The batch goes on.
"""

from __future__ import annotations

import contextlib
import csv
import fcntl
import glob
import io
import json
import logging
import math
import os
import socket
import time
import uuid
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hybrid_opt._runtime.atomic import write_atomic
from hybrid_opt.errors import InputError
from hybrid_opt.outputs import slug

__all__ = [
    "RESULT_COLUMNS",
    "BatchJob",
    "BatchSummary",
    "ProblemOutcome",
    "collect_inputs",
    "prepare_jobs",
    "read_results",
    "run_batch",
    "run_problem",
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
    "delta_mode",
    "wall_s",
)
#: statuses of a problem that did not run; ``--resume`` runs such problems again
ERROR_STATUSES = frozenset({"input_error", "error"})
RESULTS, SUMMARY = "results.csv", "summary.json"
_RESERVED = frozenset({RESULTS.lower(), SUMMARY.lower()})
_SUFFIXES = (".yaml", ".yml")
_NAME_LEN = 60  # room for a "-NNN" suffix within slug's 64


# --- inputs -----------------------------------------------------------------------------------


def _folder_files(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if p.suffix.lower() in _SUFFIXES and not p.is_dir())


def collect_inputs(inputs: Iterable[str]) -> list[Path]:
    """The problem files that inputs name, in order, each once.

    Parameters
    ----------
    inputs : iterable of str
        Problem files (any file given by name is taken, so a corrupt one becomes a row),
        folders (their ``*.yaml`` and ``*.yml`` files, not recursive: a ``robots/``
        subfolder is left alone) and glob patterns (``**`` recursive; sorted).

    Returns
    -------
    list of Path
        Without duplicates (the same file through two inputs counts once).

    Raises
    ------
    InputError
        No inputs, a name that is neither a file nor a folder, a folder without problem
        files, or a pattern that matches nothing.
    """
    files: list[Path] = []
    inputs = list(inputs)
    if not inputs:
        raise InputError("batch: no inputs (give problem files, folders or glob patterns)")
    for item in inputs:
        if any(c in item for c in "*?["):
            matches = sorted(glob.glob(item, recursive=True))
            found = []
            for m in matches:
                p = Path(m)
                if p.is_dir():
                    found += _folder_files(p)
                elif p.suffix.lower() in _SUFFIXES:
                    found.append(p)
            if not found:
                raise InputError(f"batch: {item[:200]}: the pattern matches no .yaml file")
            files += found
            continue
        p = Path(item)
        try:
            is_dir = p.is_dir()
            exists = os.path.lexists(p)
        except (OSError, ValueError) as exc:
            raise InputError(f"batch: {item[:200]}: unusable path: {exc}") from None
        if is_dir:
            found = _folder_files(p)
            if not found:
                raise InputError(f"batch: {item[:200]}: the folder holds no .yaml or .yml file")
            files += found
        elif exists:
            files.append(p)
        else:
            raise InputError(f"batch: {item[:200]}: no such file or folder")
    seen: set[str] = set()
    out = []
    for p in files:
        key = os.path.realpath(p)
        if key not in seen:
            seen.add(key)
            out.append(p)
    return out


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
        One per method (or one ``input_error`` / ``error`` row), keys :data:`RESULT_COLUMNS`.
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


def _method_row(name: str, source: str, method: str, s: dict, wall_s: float) -> dict:
    row = dict.fromkeys(RESULT_COLUMNS)
    row.update({k: s.get(k) for k in RESULT_COLUMNS if k in s})
    row.update(
        name=name,
        source=source,
        method=method,
        certified=bool(s.get("certified")),
        reason=_one_line(s.get("reason") or ""),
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


# --- results.csv ------------------------------------------------------------------------------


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
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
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
    if column in {"name", "source", "method", "status", "reason", "delta_mode"}:
        return text
    try:
        return float(text)
    except ValueError:
        return text


def read_results(path: str | Path) -> list[dict]:
    """The rows of a batch's ``results.csv`` (typed: floats, bools, None for empty).

    A last line without its newline (a write cut short by a power loss) is dropped.

    Raises
    ------
    InputError
        The file is not a ``results.csv`` of ``hybrid-opt batch`` (another header).
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read: {exc}") from None
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    reader = csv.reader(io.StringIO(text))
    header = next(reader, None)
    if header is None:
        return []
    if tuple(header) != RESULT_COLUMNS:
        raise InputError(
            f"{path}: not the results.csv of a batch (columns {', '.join(header)[:120]})"
        )
    return [
        {c: _parse_cell(c, v) for c, v in zip(RESULT_COLUMNS, line, strict=True)}
        for line in reader
        if len(line) == len(RESULT_COLUMNS)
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


# --- engines ----------------------------------------------------------------------------------


def _in_process(jobs: Sequence[BatchJob]) -> Iterator[ProblemOutcome]:
    for job in jobs:
        yield run_problem(job)


def local_cluster(workers: int):
    """A ``LocalCluster`` of ``workers`` processes, one thread each, on loopback, quiet."""
    from distributed import LocalCluster

    return LocalCluster(
        n_workers=workers,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
        silence_logs=logging.ERROR,
    )


@contextlib.contextmanager
def _quiet_dask() -> Iterator[None]:
    """Dask's own loggers at ERROR while the batch runs (their warnings would flood stderr)."""
    names = ("distributed", "dask", "tornado", "asyncio")
    old = {n: logging.getLogger(n).level for n in names}
    for n in names:
        logging.getLogger(n).setLevel(logging.ERROR)
    try:
        yield
    finally:
        for n, level in old.items():
            logging.getLogger(n).setLevel(level)


@contextlib.contextmanager
def _client(workers: int, scheduler: str | None) -> Iterator[Any]:
    """A Dask client: on ``scheduler``, else on a new LocalCluster of ``workers`` processes."""
    from distributed import Client

    if scheduler:
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError, ValueError, TypeError) as exc:
            raise InputError(
                f"--scheduler {scheduler[:200]}: cannot connect: {_one_line(exc, 200)}"
            ) from None
        try:
            yield client
        finally:
            client.close()
        return
    cluster = local_cluster(workers)
    try:
        client = Client(cluster)
        try:
            yield client
        finally:
            client.close()
    finally:
        cluster.close()


def _dask_stream(client: Any, jobs: Sequence[BatchJob]) -> Iterator[ProblemOutcome]:
    from distributed import as_completed

    token = uuid.uuid4().hex[:8]
    futures = {
        client.submit(run_problem, job, key=f"hybrid-opt-batch-{token}-{i}", pure=False): job
        for i, job in enumerate(jobs)
    }
    for fut in as_completed(list(futures)):
        job = futures.pop(fut)
        if fut.status == "finished":
            yield fut.result()
        else:  # the worker died (KilledWorker) or the task was lost: a row, not a crash
            try:
                exc = fut.exception()
                reason = f"internal error: {type(exc).__name__}: {exc}"
            except Exception as err:  # cancelled
                reason = f"internal error: {type(err).__name__}: {err}"
            yield _outcome_of_error(job, "error", reason, 0.0)
        fut.release()


# --- the batch --------------------------------------------------------------------------------


@dataclass(frozen=True)
class BatchSummary:
    """The outcome of :func:`run_batch` (counts of problems, not rows).

    Attributes
    ----------
    out : Path
    problems : int
        In the batch, including the ``skipped`` ones.
    ran, skipped : int
        Run now; done by an earlier run (``--resume``).
    certified, not_certified, input_errors, internal_errors : int
        Over every problem of ``results.csv`` (those skipped too).
    wall_s : float
        Wall time of this run, s (cluster start included).
    engine : str
        ``in-process``, ``local-cluster`` or the scheduler's address.
    workers : int
        Worker processes (threads) seen by the scheduler.
    """

    out: Path
    problems: int
    ran: int
    skipped: int
    certified: int
    not_certified: int
    input_errors: int
    internal_errors: int
    wall_s: float
    engine: str
    workers: int

    @property
    def exit_code(self) -> int:
        """1 with any internal error, else 2 with any file that did not load, else 0."""
        if self.internal_errors:
            return 1
        return 2 if self.input_errors else 0

    def line(self) -> str:
        """One line for the terminal."""
        return (
            f"batch: {self.problems} problems ({self.ran} run, {self.skipped} skipped): "
            f"{self.certified} certified, {self.not_certified} not certified, "
            f"{self.input_errors} input errors, {self.internal_errors} internal errors; "
            f"{self.wall_s:.1f} s on {self.workers} worker(s) ({self.engine}); "
            f"results in {self.out / RESULTS}"
        )


def _check_out(out: Path) -> None:
    try:
        if out.exists() and not out.is_dir():
            raise InputError(f"--out {out}: exists and is not a directory")
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"--out {str(out)[:200]}: unusable: {exc.strerror or exc}") from None


def _finite(v: Any) -> Any:
    return None if isinstance(v, float) and not math.isfinite(v) else v


def _write_summary(out: Path, meta: dict, rows: list[dict]) -> None:
    problems = {}
    for source, rs in _by_problem(rows).items():
        name = rs[0]["name"]
        problems[name] = {
            "source": source,
            "out": None if _verdict(rs) == "input_error" else name,
            "verdict": _verdict(rs),
            "results": {
                r["method"]: {
                    k: _finite(r[k]) for k in RESULT_COLUMNS if k not in ("name", "source")
                }
                for r in rs
            },
        }
    text = json.dumps({"batch": meta, "problems": problems}, indent=2, allow_nan=False)
    write_atomic(out / SUMMARY, text + "\n")


def run_batch(
    inputs: Iterable[str],
    out: str | Path,
    *,
    methods: Sequence[str] = ("all",),
    timing: bool = True,
    plots: bool = True,
    workers: int | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    progress: bool | None = None,
    on_outcome: Callable[[ProblemOutcome], None] | None = None,
) -> BatchSummary:
    """Run every problem the inputs name; write ``out/results.csv`` and ``out/summary.json``.

    Parameters
    ----------
    inputs : iterable of str
        Problem files, folders and glob patterns (:func:`collect_inputs`).
    out : path
        The batch folder (created); each problem's files go to ``out/<name>/``.
    methods : sequence of str
        Method names of :data:`hybrid_opt.planners.PLANNERS`, or ``all``.
    timing, plots : bool
        As ``solve``'s ``--no-timing`` / ``--no-plots`` (off when False).
    workers : int or None
        Worker processes of a new ``LocalCluster`` (one thread each; default the number
        of cores); 0 runs in this process, without Dask.
    scheduler : str or None
        Address of an existing Dask scheduler (``tcp://host:port``); its workers must
        import hybrid_opt and be able to write ``out`` (a shared file system).
    resume : bool
        Keep the problems of an existing ``results.csv`` that ran (rows without an
        error status) and run only the others; without it an existing ``results.csv`` is
        refused.
    progress : bool or None
        The tqdm bar on (True) or off (False); None: a bar when stderr is a terminal,
        plain lines otherwise.
    on_outcome : callable, optional
        Called with each :class:`ProblemOutcome` after its rows are written.

    Returns
    -------
    BatchSummary

    Raises
    ------
    InputError
        Bad inputs, methods, worker count or folder; an existing ``results.csv`` without
        ``resume``; a scheduler that cannot be reached.
    """
    from hybrid_opt.planners import PLANNERS

    t0 = time.perf_counter()
    methods = tuple(methods)
    for m in methods:
        if m != "all" and m not in PLANNERS:
            known = ", ".join([*PLANNERS, "all"])
            raise InputError(f"--method: unknown method {m!r} (known: {known})")
    if not methods:
        raise InputError("--method: no method given")
    if workers is not None and (isinstance(workers, bool) or workers < 0 or workers > 512):
        raise InputError(f"--workers: {workers!r}: give 0 (in this process) to 512")
    if scheduler and workers is not None:
        raise InputError("--workers and --scheduler: give one of them")
    if workers is None and not scheduler:
        scheduler = os.environ.get("DASK_SCHEDULER_ADDRESS") or None
    n_workers = (os.cpu_count() or 1) if workers is None else workers
    files = collect_inputs(inputs)
    out = Path(os.path.abspath(out))
    _check_out(out)
    results = out / RESULTS
    if results.exists() and not resume:
        raise InputError(
            f"--out {out}: {RESULTS} exists (an earlier batch): add --resume to continue "
            "it, or choose another --out"
        )
    previous = read_results(results) if results.exists() else []
    engine = "in-process" if n_workers == 0 and not scheduler else "local-cluster"
    with contextlib.ExitStack() as stack:
        client = None
        if engine != "in-process":  # connect (or start the cluster) before writing anything
            stack.enter_context(_quiet_dask())
            client = stack.enter_context(_client(n_workers, scheduler))
            if scheduler:
                engine = scheduler
        return _run(
            files, out, methods, timing, plots, previous, progress, on_outcome, client, engine, t0
        )


def _run(files, out, methods, timing, plots, previous, progress, on_outcome, client, engine, t0):
    """:func:`run_batch` once the inputs are known and the engine is up."""
    from hybrid_opt import __version__
    from hybrid_opt.runs._progress import Progress

    results = out / RESULTS
    kept: list[dict] = []
    for rs in _by_problem(previous).values():
        if _verdict(rs) not in ERROR_STATUSES:
            kept += rs
    # a fresh file with the header and the rows kept (drops rows to re-run and a cut line)
    write_atomic(results, _csv_text(kept, header=True))
    done = {r["source"]: r["name"] for r in kept}
    todo = [f for f in files if os.path.abspath(f) not in done]
    jobs = prepare_jobs(
        todo, out, methods, timing=timing, plots=plots, names=done if done else None
    )
    skipped = len(files) - len(todo)
    bar = Progress(total=len(files), skipped=skipped, bar=progress)
    seen_workers = 1
    if client is not None:
        seen_workers = max(1, len(client.scheduler_info().get("workers", {})))

    def consume(stream: Iterator[ProblemOutcome]) -> None:
        for outcome in stream:
            _append(results, outcome.rows)
            bar.update(outcome.name, outcome.verdict, outcome.wall_s)
            if on_outcome is not None:
                on_outcome(outcome)

    ready = [j for j in jobs if j.data is None]
    runnable = [j for j in jobs if j.data is not None]
    complete = False
    try:
        consume(_in_process(ready))  # files that did not load: their rows at once
        if client is None:
            consume(_in_process(runnable))
        elif runnable:
            consume(_dask_stream(client, runnable))
        complete = True
    finally:
        bar.close()
        try:
            rows = read_results(results)
        except InputError:
            rows = []
        by = _by_problem(rows)
        verdicts = [_verdict(rs) for rs in by.values()]
        summary = BatchSummary(
            out=out,
            problems=len(files),
            ran=len(jobs),
            skipped=skipped,
            certified=verdicts.count("certified"),
            not_certified=verdicts.count("not_certified"),
            input_errors=verdicts.count("input_error"),
            internal_errors=verdicts.count("error"),
            wall_s=time.perf_counter() - t0,
            engine=engine,
            workers=seen_workers if engine != "in-process" else 1,
        )
        meta = {
            "version": __version__,
            "complete": complete,
            "methods": list(methods),
            "timing": timing,
            "plots": plots,
            "engine": summary.engine,
            "workers": summary.workers,
            "host": socket.gethostname(),
            **{
                k: getattr(summary, k)
                for k in (
                    "problems",
                    "ran",
                    "skipped",
                    "certified",
                    "not_certified",
                    "input_errors",
                    "internal_errors",
                    "wall_s",
                )
            },
        }
        with contextlib.suppress(OSError, ValueError):
            _write_summary(out, meta, rows)
    return summary
