"""Work handed to a forked child process, on the second processor while the first goes on:
files the child writes into a private folder that the parent collects later (the figures,
:func:`start`), or a value the child returns (:func:`call`: planned paths, profiles).

Nothing is lost when a child fails: :meth:`Forked.collect` then returns None and
:meth:`Forked.result` raises :class:`ChildFailed`, and the caller does the work itself. A
child that takes longer than its time limit (by default :data:`CHILD_TIMEOUT_S`) is
killed. The child leaves with ``os._exit`` (no atexit handlers, no buffers flushed twice).
:func:`start` and :func:`call` return None (the caller works alone) without ``os.fork``,
without a second processor, with ``HYBRID_OPT_PARALLEL=0`` in the environment, or in a
process that runs other threads (a Dask worker: a forked child gets only the calling
thread, and a lock another thread held stays held in it for ever).
"""

from __future__ import annotations

import contextlib
import ctypes
import gc
import os
import pickle
import shutil
import signal
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

from hybrid_opt._runtime.switches import switched_off

__all__ = [
    "CHILD_TIMEOUT_S",
    "ChildFailed",
    "Forked",
    "call",
    "disabled",
    "enabled",
    "pool_initializer",
    "processors",
    "resource_tracker_without_sighup",
    "share",
    "start",
]

PR_SET_PDEATHSIG = 1  # linux/prctl.h

#: the file in a child's folder that holds what :func:`call`'s child returned (a dot file:
#: :meth:`Forked.collect` leaves it)
RESULT_FILE = ".result.pickle"

#: a child still running this long after it was started is killed (s)
CHILD_TIMEOUT_S = 120.0


class ChildFailed(RuntimeError):
    """A forked child did not return a value (it raised, crashed, or was killed)."""


def enabled() -> bool:
    """Whether this process may fork workers now: not within :func:`disabled`, ``os.fork``
    exists, it may run on two processors or more, ``HYBRID_OPT_PARALLEL`` is not ``0``
    (``false``, ``no``, ``off``), and no other thread runs in it."""
    if _disabled or not hasattr(os, "fork") or processors() < 2:
        return False
    if switched_off("HYBRID_OPT_PARALLEL"):
        return False
    return _single_threaded()


_disabled = 0  # how many disabled() blocks this process is in


@contextlib.contextmanager
def disabled() -> Iterator[None]:
    """Within the block, :func:`enabled` is False: everything is done in this process."""
    global _disabled
    _disabled += 1
    try:
        yield
    finally:
        _disabled -= 1


def _single_threaded() -> bool:
    return threading.active_count() == 1


def processors() -> int:
    """The processors this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


class Forked:
    """A forked child writing into :attr:`folder`."""

    def __init__(self, pid: int, folder: Path, timeout_s: float | None = None):
        self.pid = pid
        #: the child is killed when still running this long after it started (s; by
        #: default :data:`CHILD_TIMEOUT_S`)
        self.timeout_s = CHILD_TIMEOUT_S if timeout_s is None else timeout_s
        self.folder = folder
        self.started = time.monotonic()
        self._status: int | None = None

    def allow(self, seconds: float) -> None:
        """The child is killed when still running ``seconds`` from now (instead of
        :attr:`timeout_s` after it started)."""
        self.timeout_s = time.monotonic() - self.started + seconds

    def _wait(self) -> int:
        """The child's exit code (waiting for it, at most until the deadline; -9 when it
        was killed)."""
        if self._status is not None:
            return self._status
        deadline = self.started + self.timeout_s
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

    def result(self, shared: Mapping[str, object] | None = None) -> Any:
        """Wait for a :func:`call` child's value and return it. The objects named in
        ``shared`` stand for themselves (the parent's own, not copies); an object the value
        holds directly rather than through one of them (a problem's robot, say) comes back as
        a copy unless it is named too.

        Raises
        ------
        ChildFailed
            The child raised, crashed, was killed or left no value.
        """
        done = self.folder / RESULT_FILE
        code = self._wait()
        if not done.exists():
            shutil.rmtree(self.folder, ignore_errors=True)
            raise ChildFailed(f"the forked child {self.pid} ended with code {code}")
        try:
            with open(done, "rb") as fh:
                return _Unpickler(fh, shared or {}).load()
        except Exception as exc:  # unreadable, or an object that cannot be rebuilt here
            self.cancel()
            raise ChildFailed(f"the forked child {self.pid} left no value: {exc}") from None
        finally:
            shutil.rmtree(self.folder, ignore_errors=True)  # the child is gone: its folder too

    def cancel(self) -> None:
        """Kill the child (if it still runs) and forget its folder."""
        if self._status is None:
            with contextlib.suppress(OSError):
                os.kill(self.pid, signal.SIGKILL)
            with contextlib.suppress(OSError):
                os.waitpid(self.pid, 0)
            self._status = -9
        shutil.rmtree(self.folder, ignore_errors=True)


class _Pickler(pickle.Pickler):
    def __init__(self, fh, shared: Mapping[str, object]):
        super().__init__(fh, protocol=pickle.HIGHEST_PROTOCOL)
        self._ids = {id(obj): key for key, obj in shared.items()}

    def persistent_id(self, obj):
        return self._ids.get(id(obj))


class _Unpickler(pickle.Unpickler):
    def __init__(self, fh, shared: Mapping[str, object]):
        super().__init__(fh)
        self._shared = shared

    def persistent_load(self, pid):
        return self._shared[pid]


def call(
    fn: Callable[[], object],
    shared: Mapping[str, object] | None = None,
    timeout_s: float | None = None,
) -> Forked | None:
    """Run ``fn()`` in a forked child, which pickles what it returns for
    :meth:`Forked.result`; the objects in ``shared`` (both processes hold them: the
    child is a copy of this one) are pickled by name, not by value; a child still running
    ``timeout_s`` after it started (default :data:`CHILD_TIMEOUT_S`) is killed. None when
    :func:`enabled` is not (the caller calls ``fn`` itself)."""
    shared = dict(shared or {})

    def work(folder: Path) -> None:
        value = fn()
        part = folder / f"{RESULT_FILE}.part"
        with open(part, "wb") as fh:
            _Pickler(fh, shared).dump(value)
        part.rename(folder / RESULT_FILE)  # whole, or not there

    return start(work, timeout_s)


def _value_of(
    child: Forked | None, job: Callable[[], object], shared: Mapping[str, object] | None
) -> Any:
    """``child``'s value (:meth:`Forked.result`), or ``job()`` run in this process when there
    is no child or it failed (so what the job raises there is what the caller gets)."""
    if child is not None:
        try:
            return child.result(shared)
        except ChildFailed:
            pass
    return job()


def share(
    jobs: Sequence[Callable[[], object]],
    *,
    shared: Mapping[str, object] | None = None,
    meanwhile: Callable[[], object] | None = None,
    timeout_s: float | None = None,
) -> list:
    """The values of ``jobs``, in order, each computed in a forked child (:func:`call`,
    ``timeout_s``) while this process runs ``meanwhile()``.

    A job whose child failed (or every job, when :func:`enabled` is not, or when forking
    would overlap nothing) is run in this process afterwards, in order (so what the job raises
    here is what the caller gets).
    An exception or interrupt in this process kills the children first.
    """
    jobs = list(jobs)
    children: list[Forked | None] = [None] * len(jobs)
    try:
        if (meanwhile is not None or len(jobs) > 1) and enabled():
            for k, job in enumerate(jobs):  # each one kept at once: killed if the next fails
                children[k] = call(job, shared, timeout_s)
        if meanwhile is not None:
            meanwhile()
        return [_value_of(c, job, shared) for c, job in zip(children, jobs, strict=True)]
    finally:
        for child in children:
            if child is not None:
                child.cancel()  # a collected child is gone: nothing happens


def start(
    work: Callable[[Path], object],
    timeout_s: float | None = None,
    within: Path | None = None,
) -> Forked | None:
    """Run ``work(folder)`` in a forked child; None (the caller does the work) when
    :func:`enabled` is not, or when the fork fails. The child's folder is made in the
    temporary folder, or (``within``) as a dot folder inside a folder of the caller's, which
    :meth:`Forked.collect` leaves and whose removal removes it: a child's own child then
    leaves nothing behind when the caller is killed."""
    if not enabled():
        return None
    try:
        if within is None:
            folder = Path(tempfile.mkdtemp(prefix="hybrid_opt-"))
        else:
            folder = Path(tempfile.mkdtemp(prefix=".hybrid_opt-", dir=within))
    except OSError:  # no room for the child's folder: the caller does the work
        return None
    _flush()  # what this process has buffered is written once, not once more by the child
    # the child's collector leaves what exists now alone (gc.freeze): it would otherwise walk
    # the whole inherited heap, copying every page it touches; this process's is as it was
    # (unless someone else froze objects first: then their freeze stands and so does ours)
    thaw = gc.get_freeze_count() == 0
    parent = os.getpid()
    gc.freeze()
    try:
        pid = os.fork()
    except OSError:
        pid = -1
    if pid and thaw:
        gc.unfreeze()
    if pid < 0:
        shutil.rmtree(folder, ignore_errors=True)
        return None
    if pid == 0:  # the child
        code = 1
        try:
            _die_with(parent)
            work(folder)
            code = 0
        except BaseException:  # any failure at all: the parent does the work instead
            code = 1
        finally:
            _flush()  # the child's own notices (a kernel compiled, say)
            os._exit(code)
    return Forked(pid, folder, timeout_s)


def _die_with(parent: int) -> bool:
    """Have the kernel kill this child when its parent dies, even by SIGKILL (Linux's
    ``PR_SET_PDEATHSIG``); a parent already gone ends the child now. False where the kernel
    has no such request (then nothing is done)."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) != 0:
            return False
    except (OSError, AttributeError):
        return False
    if os.getppid() != parent:  # it died before the request was made
        os._exit(1)
    return True


#: how often a pool worker without ``PR_SET_PDEATHSIG`` looks for its parent (s)
PARENT_POLL_S = 0.5


def pool_initializer(parent: int, init: Callable[..., object] | None, *args: object) -> None:
    """The ``initializer`` of a process pool whose workers must die with the process that
    started them (``parent``, its pid), even when it is killed by SIGKILL: a worker busy
    on a long task would otherwise run on for the task's length, and a worker waiting for
    one for ever. Then ``init(*args)``, the pool's own initializer, if any.

    On Linux the kernel kills the worker the instant its parent dies
    (``PR_SET_PDEATHSIG``); elsewhere a daemon thread of the worker ends it within
    :data:`PARENT_POLL_S` of seeing another parent.
    """
    if not _die_with(parent):
        threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()
    if init is not None:
        init(*args)


def _watch_parent(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(PARENT_POLL_S)
    os._exit(1)


def _flush() -> None:
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):  # a closed or replaced stream: nothing to flush
            stream.flush()


def resource_tracker_without_sighup() -> None:
    """Start multiprocessing's resource tracker (the process a pool's or a Dask cluster's
    queues and locks register with; once per process) with SIGHUP blocked. It ignores SIGINT
    and SIGTERM by itself; a hangup of the process group would end it, and the one started
    in its place print a ``KeyError`` traceback for each name it never knew. Call it before
    starting the pool."""
    from multiprocessing import resource_tracker

    held = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGHUP})
    try:
        resource_tracker.ensure_running()
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, held)
