"""Where a batch's jobs run: in this process, or on Dask (a quiet ``LocalCluster`` on
loopback, or an existing scheduler), outcomes streamed back as they finish; a worker that
dies gives its problem an ``error`` outcome."""

from __future__ import annotations

import contextlib
import logging
import uuid
from collections.abc import Iterator, Sequence
from typing import Any

from hybrid_opt._runtime import forked
from hybrid_opt._runtime.interrupts import deferred
from hybrid_opt.errors import InputError
from hybrid_opt.runs._batch_jobs import (
    BatchJob,
    ProblemOutcome,
    _one_line,
    _outcome_of_error,
    run_problem,
)

__all__ = ["cluster_workers", "local_cluster"]


def _in_process(jobs: Sequence[BatchJob]) -> Iterator[ProblemOutcome]:
    for job in jobs:
        yield run_problem(job)


def cluster_workers(workers: int) -> int:
    """The worker processes of a local cluster asked ``workers``: at most one per processor
    this process may run on (:func:`hybrid_opt._runtime.forked.processors`). A problem keeps
    one processor busy, so more workers would only share them, each paying its start-up
    (64 on 2 processors: Dask's start-up times out and floods stderr with its errors)."""
    return max(1, min(workers, forked.processors()))


def local_cluster(workers: int):
    """A ``LocalCluster`` of ``workers`` processes (at most :func:`cluster_workers`), one
    thread each, on loopback, quiet; its workers ignore SIGINT and SIGHUP
    (:mod:`hybrid_opt.runs._batch_worker`: the batch's own process stops on them, and closes
    the cluster)."""
    from distributed import LocalCluster

    forked.resource_tracker_without_sighup()
    return LocalCluster(
        n_workers=cluster_workers(workers),
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
        silence_logs=logging.ERROR,
        preload=["hybrid_opt.runs._batch_worker"],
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
    # a signal must not cut the cluster's start or close: a cluster half started would be
    # closed again by Dask's exit handler, which fails (an AssertionError on its workers'
    # status) and leaves worker processes behind; the interrupt is raised once it is done
    cluster = client = None
    try:
        with deferred():
            cluster = local_cluster(workers)
            client = Client(cluster)
        yield client
    finally:
        with deferred():
            try:
                if client is not None:
                    client.close()
            finally:
                if cluster is not None:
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
