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

One batch at a time writes a folder: a batch holds a lock (``flock`` on
``DIR/.hybrid-opt-batch.flock``) from its start to its end, and a second batch into the
same ``--out`` is refused at once (exit 2) rather than queued: it would otherwise either
wait for hours or rewrite ``results.csv`` under the first one's appends.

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
import json
import math
import os
import socket
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hybrid_opt._runtime.atomic import write_atomic
from hybrid_opt.errors import InputError
from hybrid_opt.outputs import check_out, column_units, csv_header, hold_lock
from hybrid_opt.runs._batch_csv import (
    ERROR_STATUSES,
    RESULT_COLUMNS,
    RESULTS,
    SUMMARY,
    _append,
    _by_problem,
    _csv_text,
    _untimed,
    _verdict,
    read_results,
)
from hybrid_opt.runs._batch_engine import _client, _dask_stream, _in_process, _quiet_dask
from hybrid_opt.runs._batch_inputs import collect_inputs
from hybrid_opt.runs._batch_jobs import ProblemOutcome, prepare_jobs

__all__ = ["BATCH_LOCK", "BatchSummary", "run_batch"]

#: the lock a running batch holds in its folder (not of the shape ``.NAME.lock`` of a
#: problem's folder inside it)
BATCH_LOCK = ".hybrid-opt-batch.flock"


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
    not_timed : int
        Of the ``certified``: those none of whose certified paths is timed, though timing
        was asked for (``results.csv``'s ``timing`` says why).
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
    not_timed: int = 0

    @property
    def exit_code(self) -> int:
        """The first that applies: 1 some problem had an internal error; 2 some file did
        not load; 3 some problem has no certified path; 4 some certified problem has no
        timed path; else 0 (the table of :mod:`hybrid_opt.cli`)."""
        if self.internal_errors:
            return 1
        if self.input_errors:
            return 2
        if self.not_certified:
            return 3
        return 4 if self.not_timed else 0

    def line(self) -> str:
        """One line for the terminal."""
        return (
            f"batch: {self.problems} problems ({self.ran} run, {self.skipped} skipped): "
            f"{self.certified} certified ({self.not_timed} of them not timed), "
            f"{self.not_certified} not certified, "
            f"{self.input_errors} input errors, {self.internal_errors} internal errors; "
            f"{self.wall_s:.1f} s on {self.workers} worker(s) ({self.engine}); "
            f"results in {self.out / RESULTS}"
        )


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
    written = {RESULTS: csv_header(out / RESULTS)} if (out / RESULTS).is_file() else {}
    columns = column_units(written)  # the unit of each column of results.csv
    body = {"batch": meta, "problems": problems, "columns": columns}
    text = json.dumps(body, indent=2, allow_nan=False)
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
        Worker processes of a new ``LocalCluster`` (one thread each; default, and at
        most, the processors this process may run on); 0 runs in this process, without Dask.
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
        Bad inputs, methods, worker count or folder (the root folder, one that cannot be
        written); another batch running into ``out``; an existing ``results.csv`` without
        ``resume``, or one that is not a regular file; a scheduler that cannot be reached.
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
    check_out(out, inside=True)  # the root folder, a NUL, an unwritable path: refused
    out = Path(os.path.abspath(out))
    results = out / RESULTS
    engine = "in-process" if n_workers == 0 and not scheduler else "local-cluster"
    with contextlib.ExitStack() as stack:
        busy = (
            f"--out {str(out)[:200]}: another batch is running into this folder (lock "
            f"{BATCH_LOCK}); wait for it to finish, then add --resume, or choose another --out"
        )
        stack.enter_context(hold_lock(out / BATCH_LOCK, out, 0.0, busy=busy))
        if (results.exists() or results.is_symlink()) and not resume:
            raise InputError(
                f"--out {out}: {RESULTS} exists (an earlier batch): add --resume to continue "
                "it, or choose another --out"
            )
        previous = read_results(results) if results.exists() else []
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
            not_timed=sum(_untimed(rs) for rs in by.values()),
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
                    "not_timed",
                    "input_errors",
                    "internal_errors",
                    "wall_s",
                )
            },
        }
        with contextlib.suppress(OSError, ValueError):
            _write_summary(out, meta, rows)
    return summary
