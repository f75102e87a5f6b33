"""The background compile of kernel libraries: ``python -m hybrid_opt._runtime.kernel_worker
PGID JOB FD [JOB FD ...]`` (started by :func:`hybrid_opt._runtime.kernel_cache.compiled`,
detached, in a process group of its own; one process for the jobs of a
:func:`~hybrid_opt._runtime.kernel_cache.together` block).

It ignores the terminal's interrupt and hangup (the command they stop has handed its compile
over), takes the least CPU priority there is (``SCHED_IDLE`` where Linux has it, before it
imports CasADi; then ``nice`` 19; both inherited by the compiler), and waits for the command
that started it to end (its process group PGID, a shell's job, to be empty; PGID 0: no
wait) or for ``HYBRID_OPT_COMPILE_WAIT`` seconds (default :data:`COMMAND_WAIT_S`, at most
:data:`MAX_WAIT_S`), whichever comes first. A compile beside the solve that asked for it
slows that solve even at the least priority (the caches and the memory it shares: the
paper's ``fast`` plan on the virtual machine 1.19 s alone, 2.19-2.41 s beside its
compiles), so it runs once the command is done, or beside a long one (a batch) after the
wait. Then it bounds its CPU time by the compile's timeout and builds each job's library in
turn
(:func:`~hybrid_opt._runtime.kernel_cache.build_job`). Nothing is printed: it has no
terminal; a failed build leaves no library, no job and a ``.failed-*`` note with its reason
(no run tries it again for a day).
"""

from __future__ import annotations

import contextlib
import os
import resource
import signal
import sys
import time

__all__ = ["COMMAND_WAIT_S", "MAX_WAIT_S", "command_wait_s", "main"]

#: the longest a compile waits for the command that asked for it to end (s)
COMMAND_WAIT_S = 30.0
#: the most ``HYBRID_OPT_COMPILE_WAIT`` may ask (s): a waiting compile holds its jobs' locks
MAX_WAIT_S = 3600.0
#: how often it looks (s)
_POLL_S = 0.05


def command_wait_s() -> float:
    """``HYBRID_OPT_COMPILE_WAIT`` (s, 0 to :data:`MAX_WAIT_S`), else
    :data:`COMMAND_WAIT_S`."""
    try:
        value = float(os.environ.get("HYBRID_OPT_COMPILE_WAIT", COMMAND_WAIT_S))
    except ValueError:
        return COMMAND_WAIT_S
    return min(value, MAX_WAIT_S) if value >= 0 else COMMAND_WAIT_S  # NaN: >= is False


def await_command(pgid: int, wait_s: float) -> bool:
    """Sleep until no process is left in the group ``pgid`` or ``wait_s`` seconds have
    passed; True when the group ended."""
    end = time.monotonic() + wait_s
    while True:
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return True
        except PermissionError:
            pass  # a group of another user's: there, so waited for
        if time.monotonic() >= end:
            return False
        time.sleep(_POLL_S)


def main(argv: list[str]) -> int:
    """Build the library of each job file of ``argv[1:]`` (pairs: the job file, the
    descriptor of its lock, handed over and held to the end) once the process group
    ``argv[0]`` has ended (or after :func:`command_wait_s`); 0 when all were built, 1 when
    one was not."""
    for sig in (signal.SIGINT, signal.SIGHUP):
        signal.signal(sig, signal.SIG_IGN)
    try:
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
    except (AttributeError, OSError):
        pass  # not Linux: nice alone
    jobs = list(zip(argv[1::2], (int(fd) for fd in argv[2::2]), strict=False))
    if int(argv[0]) > 0:
        await_command(int(argv[0]), command_wait_s())
    # CasADi (about 0.15 s of CPU to import) only now, at the least priority
    from hybrid_opt._runtime.kernel_cache import COMPILE_TIMEOUT_S, build_job

    try:
        os.nice(19)
        _, hard = resource.getrlimit(resource.RLIMIT_CPU)
        cap = COMPILE_TIMEOUT_S * max(len(jobs), 1)
        cap = cap if hard == resource.RLIM_INFINITY else min(cap, hard)
        resource.setrlimit(resource.RLIMIT_CPU, (cap, hard))
    except (OSError, ValueError):
        pass  # a priority or a limit this system refuses: the compile is still bounded in time
    failed = 0
    for job, fd in jobs:
        try:
            build_job(job, fd)
        except Exception:  # no terminal to tell: build_job left its .failed-* note
            failed += 1
        finally:
            with contextlib.suppress(OSError):
                os.close(fd)  # its lock: the job is done
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
