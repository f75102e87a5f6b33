"""Signals honoured: SIGINT, SIGTERM and SIGHUP stop a run with :class:`Interrupted`.

CasADi catches a ``KeyboardInterrupt`` raised while IPOPT runs and returns early with the
status ``NonIpopt_Exception_Thrown``: :func:`raise_if_stopped` turns that back into the
interrupt, so a solver stopped by a signal never yields a result (let alone a certified one).

A step that must not be cut in the middle (a Dask cluster starting or closing, the final
switch of the outputs) runs :func:`deferred`: a signal received there raises when the step
ends. (Before the command line's imports, ``hybrid_opt.__main__`` makes a signal end the
process at once with ``128 + signum``.)
"""

from __future__ import annotations

import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager

from hybrid_opt.errors import Interrupted

__all__ = [
    "STOPPED_STATUSES",
    "blocked",
    "deferred",
    "handle_signals",
    "pending",
    "raise_if_stopped",
]

#: IPOPT statuses CasADi returns when a Python exception (an interrupt) stopped the solve
STOPPED_STATUSES = frozenset({"NonIpopt_Exception_Thrown", "User_Requested_Stop"})
SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)

_received: list[int] = []
_deferring = 0  # how many deferred() blocks (or handler changes) the main thread is in
_count = 0  # signals received by this process's handler, ever (never cleared)


def _handler(signum, frame):
    global _count
    _count += 1
    _received.append(signum)
    if not _deferring:
        raise Interrupted(signum)


@contextmanager
def handle_signals() -> Iterator[None]:
    """Within the block, SIGINT, SIGTERM and SIGHUP raise :class:`Interrupted` (main thread
    only; elsewhere the block does nothing).

    A signal received while the handlers change hands (on entry, on exit) is told once they
    are in place (on exit: unless the block raised). An :class:`Interrupted` that Python
    could not raise where the signal landed (in a weakref callback, a ``__del__``, an exit
    handler: it would print "Exception ignored" and go on) is not printed: it stays
    recorded, and :func:`pending` tells it.
    """
    global _deferring
    if threading.current_thread() is not threading.main_thread():
        yield  # signals cannot be handled here
        return
    _received.clear()
    hook = sys.unraisablehook
    old = {}
    _deferring += 1
    try:
        for s in SIGNALS:
            old[s] = signal.signal(s, _handler)
        sys.unraisablehook = _quiet_interrupts(hook)
    finally:
        _deferring -= 1
    try:
        if _received and not _deferring:
            raise Interrupted(_received[-1])
        yield
    except BaseException:
        _restore(old, hook)
        raise
    late = _restore(old, hook)
    if late is not None:
        raise late


def _restore(old: dict, hook) -> Interrupted | None:
    """Put the handlers of before :func:`handle_signals` back; the interrupt of a signal
    received meanwhile, if any. Forget this block's signals (they must not stop a later
    one)."""
    global _deferring
    seen = _count
    _deferring += 1
    try:
        for s, h in old.items():
            signal.signal(s, h)
        sys.unraisablehook = hook
    finally:
        _deferring -= 1
    late = Interrupted(_received[-1]) if _count > seen and not _deferring else None
    _received.clear()
    return late


def _quiet_interrupts(previous):
    """An unraisable-exception hook that drops :class:`Interrupted` (recorded already) and
    hands every other exception to ``previous``."""

    def hook(unraisable):
        if not isinstance(unraisable.exc_value, Interrupted):
            previous(unraisable)

    return hook


def raise_if_stopped(status: str) -> None:
    """Raise the interrupt that stopped a solver, if its status says one did.

    Raises
    ------
    Interrupted
        With the signal received (SIGINT when none was recorded: Python's own SIGINT
        handler raised the ``KeyboardInterrupt``).
    """
    if status in STOPPED_STATUSES:
        raise Interrupted(_received[-1] if _received else signal.SIGINT)


def pending() -> Interrupted | None:
    """The interrupt of a signal received in the current :func:`handle_signals` block, if
    any (a handler raising inside a C extension can surface as another exception: the CLI
    asks this to report it as the interrupt it was)."""
    return Interrupted(_received[-1]) if _received else None


@contextmanager
def deferred() -> Iterator[None]:
    """Within a :func:`handle_signals` block, a step a signal must not cut (a Dask cluster
    starting or closing): a signal received in it is recorded and raises
    :class:`Interrupted` when the step ends (unless the step raised: then its own exception
    goes on, and :func:`pending` tells the interrupt)."""
    global _deferring
    if threading.current_thread() is not threading.main_thread():
        yield  # Python's handlers run in the main thread only: nothing to hold back here
        return
    seen = _count
    _deferring += 1
    try:
        yield
    finally:
        _deferring -= 1
    if not _deferring and _count > seen and _received:
        raise Interrupted(_received[-1])


@contextmanager
def blocked() -> Iterator[None]:
    """Hold SIGINT, SIGTERM and SIGHUP back for a short critical step (the final switch of
    the outputs): they are delivered, and raise, when the block ends (held back for this
    thread by its signal mask, and for Python's handler, which runs in the main thread even
    when another thread takes the signal, by :func:`deferred`)."""
    with deferred():
        old = signal.pthread_sigmask(signal.SIG_BLOCK, SIGNALS)
        try:
            yield
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)
