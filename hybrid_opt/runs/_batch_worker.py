"""What each worker process of a batch's own ``LocalCluster`` runs first (a Dask preload,
:func:`dask_setup`): it ignores SIGINT and SIGHUP, and keeps its shutdown's noise off
stderr.

A Ctrl-C (or a terminal's hangup) goes to the whole process group: the batch's process
stops on it and closes the cluster, which ends its workers (by SIGTERM, then SIGKILL), so a
worker has nothing to do with the signal itself; left to Python's and asyncio's default
handling it would print a ``KeyboardInterrupt`` traceback each (SIGINT) or end without its
cluster knowing (SIGHUP). A worker whose batch process dies (even by SIGKILL) ends on its
own: Dask's worker process watches a pipe from its parent and exits when it closes.

A worker whose heartbeat is on its way when the cluster closes logs the failed heartbeat
with a ``CommClosedError`` traceback (and, with more workers than processors, many of
them): :class:`HeartbeatAtShutdown` drops that one record; every other error of the worker
is still logged.
"""

from __future__ import annotations

import logging
import signal

__all__ = ["IGNORED", "HeartbeatAtShutdown", "dask_setup"]

#: the signals a batch's worker process ignores
IGNORED = (signal.SIGINT, signal.SIGHUP)


class HeartbeatAtShutdown(logging.Filter):
    """Drops the worker's "Failed to communicate with scheduler during heartbeat" record
    (the scheduler has gone: the cluster is closing, and the worker goes with it)."""

    def filter(self, record: logging.LogRecord) -> bool:
        return not str(record.msg).startswith("Failed to communicate with scheduler")


def dask_setup(worker) -> None:
    """Dask's preload hook, called in the worker process once it starts (``worker``: the
    ``distributed.Worker``, unused)."""
    for s in IGNORED:
        try:
            signal.signal(s, signal.SIG_IGN)
        except ValueError:  # not the process's main thread: signals cannot be set here
            pass
    logging.getLogger("distributed.worker").addFilter(HeartbeatAtShutdown())
