"""Work handed to a forked child process, which writes files into a private folder that the
parent collects later (the figures, drawn on the second processor while the first goes on).

Nothing is lost when a child fails: :meth:`Forked.collect` then returns None and the caller
does the work itself. A child that takes longer than :data:`CHILD_TIMEOUT_S` is killed. The
child leaves with ``os._exit`` (no atexit handlers, no buffers flushed twice). Without
``os.fork`` or a second processor, :func:`start` returns None.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

__all__ = ["CHILD_TIMEOUT_S", "Forked", "processors", "start"]

#: a child still running this long after it was started is killed (s)
CHILD_TIMEOUT_S = 120.0


def processors() -> int:
    """The processors this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


class Forked:
    """A forked child writing into :attr:`folder`."""

    def __init__(self, pid: int, folder: Path):
        self.pid = pid
        self.folder = folder
        self.started = time.monotonic()
        self._status: int | None = None

    def _wait(self) -> int:
        """The child's exit code (waiting for it, at most until the deadline); -9 when it
        was killed."""
        if self._status is not None:
            return self._status
        deadline = self.started + CHILD_TIMEOUT_S
        try:
            while True:
                done, status = os.waitpid(self.pid, os.WNOHANG)
                if done:
                    self._status = os.waitstatus_to_exitcode(status)
                    return self._status
                if time.monotonic() > deadline:
                    self.cancel()
                    return self._status
                time.sleep(0.002)
        except BaseException:  # an interrupt while waiting: the child goes with it
            self.cancel()
            raise

    def collect(self, directory: Path) -> list[Path] | None:
        """Wait for the child and move the files it wrote into ``directory``: their new paths
        (sorted; empty when it had nothing to write), or None when it failed."""
        try:
            if self._wait() != 0:
                return None
            directory = Path(directory)
            out = []
            for f in sorted(self.folder.iterdir()):
                if f.name.startswith("."):
                    continue  # a temporary file of the child's
                target = directory / f.name
                shutil.move(str(f), str(target))
                out.append(target)
            return out
        finally:
            shutil.rmtree(self.folder, ignore_errors=True)

    def cancel(self) -> None:
        """Kill the child (if it still runs) and forget its folder."""
        if self._status is None:
            with contextlib.suppress(OSError):
                os.kill(self.pid, signal.SIGKILL)
            with contextlib.suppress(OSError):
                os.waitpid(self.pid, 0)
            self._status = -9
        shutil.rmtree(self.folder, ignore_errors=True)


def start(work: Callable[[Path], object]) -> Forked | None:
    """Run ``work(folder)`` in a forked child; None (the caller does the work) without
    ``os.fork`` or a second processor, or when the fork fails."""
    if not hasattr(os, "fork") or processors() < 2:
        return None
    folder = Path(tempfile.mkdtemp(prefix="hybrid_opt-"))
    try:
        pid = os.fork()
    except OSError:
        shutil.rmtree(folder, ignore_errors=True)
        return None
    if pid == 0:  # the child
        code = 1
        try:
            work(folder)
            code = 0
        except BaseException:  # any failure at all: the parent does the work instead
            code = 1
        finally:
            os._exit(code)
    return Forked(pid, folder)
