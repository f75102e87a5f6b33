"""The command's drawing process: forked at a ``solve``'s first step, it imports matplotlib on
the second processor while the command imports the stages and proves the endpoints (a
processor the command leaves idle until its planning children start), then draws the
figures from their plain data (:func:`hybrid_opt.outputs._figures.figure_jobs`).

:func:`start_drawer` forks it (:func:`hybrid_opt._runtime.forked.start`: nothing without a
second processor, with ``HYBRID_OPT_PARALLEL=0`` or beside other threads), :func:`claim`
hands it to the one :func:`~hybrid_opt.outputs._figures.plot_results` that uses it,
:func:`stop_drawer` ends one nobody claimed. The jobs go through a pipe, as a length and a
pickle of numbers, arrays and text: the drawing process imports numpy, matplotlib and
:mod:`hybrid_opt.outputs._figure_draw`, nothing of the stages. It draws two figures while a
forked child of its own draws the rest, into a private folder that this process collects. A
drawing process that fails, is killed, or is not done :data:`DRAW_TIMEOUT_S` after its jobs
were sent leaves every figure to this process; it dies with this process
(``PR_SET_PDEATHSIG``), and a signal that reaches it ends it without a word (the command
says what stopped it).
"""

from __future__ import annotations

import os
import pickle
import select
import struct
import time
from pathlib import Path

from hybrid_opt._runtime import forked

__all__ = ["DRAW_TIMEOUT_S", "Drawer", "claim", "figure_imports", "start_drawer", "stop_drawer"]

#: a drawing process not done this long after its jobs were sent is killed (s); its own
#: child is given half of it, so that the drawing process can still draw that child's
#: figures itself
DRAW_TIMEOUT_S = forked.CHILD_TIMEOUT_S
#: the jobs not read by the drawing process within this long are drawn by the command (s)
SEND_TIMEOUT_S = 30.0
#: what the drawing process imports before it waits
IMPORTS = ("matplotlib.figure", "matplotlib.backends.backend_agg")
#: the jobs drawn by a forked child (the drawing process's, or the command's without one),
#: about half the drawing: on the paper's example 0.42 + 0.10 s of CPU, against 0.35 +
#: 0.20 s for platforms and measures
THEIRS = ("delta", "profiles", "forces", "task_profiles")
_HEADER = struct.Struct("<Q")

_prepared: Drawer | None = None


def _forget() -> None:
    """In a forked child of the command (a planning child, a figures child): the drawing
    process is not its own; its end of the pipe is closed, so that the command's exit is
    the drawing process's end of file."""
    global _prepared
    drawer, _prepared = _prepared, None
    if drawer is not None and drawer._fd >= 0:
        try:
            os.close(drawer._fd)
        except OSError:
            pass
        drawer._fd = -1


os.register_at_fork(after_in_child=_forget)


class Drawer:
    """A drawing process waiting for its jobs."""

    def __init__(self, child: forked.Forked, jobs_fd: int):
        self._child = child
        self._fd = jobs_fd

    def draw(self, jobs: list[tuple[str, dict]], directory: Path, meanwhile=None):
        """Send ``jobs`` (``(name, data)``, data plain) and, while they are drawn, call
        ``meanwhile()`` (once, whatever became of the drawing process); then move the
        figures into ``directory``: their paths, or None when the drawing process failed
        (nothing moved). What ``meanwhile`` raises is raised here, the drawing process
        killed first."""
        try:
            sent = _send(self._fd, pickle.dumps(jobs, protocol=pickle.HIGHEST_PROTOCOL))
        finally:
            self._close()
        if sent:
            self._child.allow(DRAW_TIMEOUT_S)
        else:  # gone, or not reading: the figures are the caller's
            self._child.cancel()
        try:
            if meanwhile is not None:
                meanwhile()
        except BaseException:
            self._child.cancel()
            raise
        return self._child.collect(Path(directory))  # None once cancelled

    def stop(self) -> None:
        """End the drawing process unused (it was waiting: nothing is lost)."""
        self._close()
        self._child.cancel()

    def _close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


def start_drawer() -> None:
    """Fork the drawing process, to be claimed by the next
    :func:`~hybrid_opt.outputs._figures.plot_results` of this process (one at most: a
    second call while one waits does nothing)."""
    global _prepared
    if _prepared is not None or not forked.enabled():
        return
    read_fd, write_fd = os.pipe()

    def serve(folder: Path) -> None:
        os.close(write_fd)  # the jobs' end: the command's alone (its other children: _forget)
        _serve(read_fd, folder)

    # it waits for its jobs without a limit: its clock starts when they are sent (allow)
    child = forked.start(serve)
    os.close(read_fd)
    if child is None:
        os.close(write_fd)
        return
    _prepared = Drawer(child, write_fd)


#: what drawing a run's figures and views imports in the command's own process: all of it
#: without a drawing process (matplotlib, 0.35-0.65 s of CPU by the machine's speed), only
#: the figures' data and the views beside one
_OWN_IMPORTS = ("hybrid_opt.outputs._figures", "hybrid_opt.outputs._views")


def figure_imports() -> tuple[str, ...]:
    """The modules this process needs to draw a run's figures and views
    (:func:`hybrid_opt.runs.run` imports them while its children plan): matplotlib's only
    when no drawing process waits."""
    return _OWN_IMPORTS if _prepared is not None else (*IMPORTS, *_OWN_IMPORTS)


def claim() -> Drawer | None:
    """The waiting drawing process, now the caller's (None: there is none)."""
    global _prepared
    drawer, _prepared = _prepared, None
    return drawer


def stop_drawer() -> None:
    """End a drawing process nobody claimed (an error before the figures)."""
    drawer = claim()
    if drawer is not None:
        drawer.stop()


def _send(fd: int, payload: bytes) -> bool:
    """Write a length and ``payload`` into the pipe; False when the drawing process is gone
    or has not read it within :data:`SEND_TIMEOUT_S` (still importing, on a machine that
    busy)."""
    view = memoryview(_HEADER.pack(len(payload)) + payload)
    deadline = time.monotonic() + SEND_TIMEOUT_S
    os.set_blocking(fd, False)
    try:
        while view:
            left = deadline - time.monotonic()
            if left <= 0:
                return False
            _, ready, _ = select.select([], [fd], [], left)
            if not ready:
                continue
            try:
                view = view[os.write(fd, view[: 1 << 16]) :]
            except BlockingIOError:
                continue
    except OSError:  # BrokenPipeError: the drawing process is gone
        return False
    return True


def _read(fd: int, n: int) -> bytes:
    parts, got = [], 0
    while got < n:
        part = os.read(fd, min(n - got, 1 << 20))
        if not part:
            raise EOFError("the command ended before it sent its figures")
        parts.append(part)
        got += len(part)
    return b"".join(parts)


def _serve(fd: int, folder: Path) -> None:
    """The drawing process: import, wait for the jobs, draw them into ``folder`` (two
    processes: this one and a forked child, :data:`THEIRS`)."""
    import importlib

    for name in IMPORTS:
        importlib.import_module(name)
    from hybrid_opt.outputs._figure_draw import draw

    (size,) = _HEADER.unpack(_read(fd, _HEADER.size))
    jobs = pickle.loads(_read(fd, size))
    os.close(fd)
    theirs = [j for j in jobs if j[0] in THEIRS]
    child = None
    if theirs:
        child = forked.start(lambda into: draw(into, theirs), DRAW_TIMEOUT_S / 2, within=folder)
    try:
        draw(folder, [j for j in jobs if j[0] not in THEIRS])
    except BaseException:
        if child is not None:
            child.cancel()
        raise
    if child is None or child.collect(folder) is None:  # none, or it failed: drawn here
        draw(folder, theirs)
