"""The background compile of one kernel library: ``python -m hybrid_opt._runtime.kernel_worker
JOB`` (started by :func:`hybrid_opt._runtime.kernel_cache.compiled`, detached, in a process
group of its own).

It ignores the terminal's interrupt and hangup (the command they stop has handed its compile
over), takes the least CPU priority there is (``SCHED_IDLE`` where Linux has it, and ``nice``
19, both inherited by the compiler), so that it runs on processor time the command that
started it leaves idle, bounds its CPU time by the compile's timeout, and then builds the
job's library (:func:`~hybrid_opt._runtime.kernel_cache.build_job`). Nothing is printed: it
has no terminal; a failed build leaves no library and no job, and the next run that needs
the library schedules it again.
"""

from __future__ import annotations

import os
import resource
import signal
import sys

from hybrid_opt._runtime.kernel_cache import COMPILE_TIMEOUT_S, build_job

__all__ = ["main"]


def main(argv: list[str]) -> int:
    """Build the library of the job file ``argv[0]``, holding its lock (the descriptor
    ``argv[1]``, handed over); 0 when built, 1 when not."""
    for sig in (signal.SIGINT, signal.SIGHUP):
        signal.signal(sig, signal.SIG_IGN)
    try:
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
    except (AttributeError, OSError):
        pass  # not Linux: nice alone
    try:
        os.nice(19)
        _, hard = resource.getrlimit(resource.RLIMIT_CPU)
        cap = COMPILE_TIMEOUT_S if hard == resource.RLIM_INFINITY else min(COMPILE_TIMEOUT_S, hard)
        resource.setrlimit(resource.RLIMIT_CPU, (cap, hard))
    except (OSError, ValueError):
        pass  # a priority or a limit this system refuses: the compile is still bounded in time
    try:
        build_job(argv[0], int(argv[1]) if len(argv) > 1 else None)
    except Exception:  # no terminal to tell; the next run schedules it again
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
