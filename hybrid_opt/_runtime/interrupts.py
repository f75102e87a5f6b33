"""Signals honoured: SIGINT, SIGTERM and SIGHUP stop a run with :class:`Interrupted`.

CasADi catches a ``KeyboardInterrupt`` raised while IPOPT runs and returns early with the
status ``NonIpopt_Exception_Thrown``: :func:`raise_if_stopped` turns that back into the
interrupt, so a solver stopped by a signal never yields a result (let alone a certified one).
"""

from __future__ import annotations

import signal
from collections.abc import Iterator
from contextlib import contextmanager

from hybrid_opt.errors import Interrupted

__all__ = ["STOPPED_STATUSES", "blocked", "handle_signals", "pending", "raise_if_stopped"]

#: IPOPT statuses CasADi returns when a Python exception (an interrupt) stopped the solve
STOPPED_STATUSES = frozenset({"NonIpopt_Exception_Thrown", "User_Requested_Stop"})
SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)

_received: list[int] = []


def _handler(signum, frame):
    _received.append(signum)
    raise Interrupted(signum)


@contextmanager
def handle_signals() -> Iterator[None]:
    """Within the block, SIGINT, SIGTERM and SIGHUP raise :class:`Interrupted` (main thread
    only; elsewhere the block does nothing)."""
    try:
        old = {s: signal.signal(s, _handler) for s in SIGNALS}
    except ValueError:  # not the main thread: signals cannot be handled here
        yield
        return
    _received.clear()
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        _received.clear()  # a signal of this block must not stop a later one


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
def blocked() -> Iterator[None]:
    """Hold SIGINT, SIGTERM and SIGHUP back for a short critical step (the final switch of
    the outputs): they are delivered, and raise, when the block ends."""
    old = signal.pthread_sigmask(signal.SIG_BLOCK, SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)
