"""Where a batch's jobs run: in this process, or on Dask (a quiet ``LocalCluster`` on
loopback, or an existing scheduler), outcomes streamed back as they finish; a worker that
dies gives its problem an ``error`` outcome."""

from __future__ import annotations

import contextlib
import logging
import uuid
from collections.abc import Iterator, Sequence
from typing import Any

from hybrid_opt.errors import InputError
from hybrid_opt.runs._batch_jobs import (
    BatchJob,
    ProblemOutcome,
    _one_line,
    _outcome_of_error,
    run_problem,
)

__all__ = ["local_cluster"]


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
