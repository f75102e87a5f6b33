"""The ``hybrid-opt`` command's entry point (the console script, and ``python -m hybrid_opt``).

Its first step, before the command line's imports (0.1-0.2 s: argparse, the outputs' door,
the errors), makes SIGINT, SIGTERM and SIGHUP end the process at once with ``128 +
signum`` (130, 143, 129) and one line on stderr: Python's own handler would print a
``KeyboardInterrupt`` traceback from whatever module was being imported, and SIGTERM or
SIGHUP would end it with no word. Nothing is written yet that a sudden end could cut.
:func:`hybrid_opt.cli.console` then installs the handlers that stop a run cleanly. The
module imports nothing but :mod:`os` and the built-in ``_signal`` before that step.
"""

import _signal  # the C module, built in: at once (signal.py builds its enums first)
import os

#: the signals honoured, as in :mod:`hybrid_opt._runtime.interrupts`, and their names
_NAMES = {_signal.SIGINT: "SIGINT", _signal.SIGTERM: "SIGTERM", _signal.SIGHUP: "SIGHUP"}
SIGNALS = tuple(_NAMES)


def _exit_now(signum, frame):
    try:
        os.write(2, f"hybrid-opt: interrupted by {_NAMES.get(signum, signum)}: stopped\n".encode())
    except OSError:  # no stderr: no one to tell
        pass
    os._exit(128 + signum)


def console() -> None:
    """``hybrid-opt``: signals honoured from here on, then :func:`hybrid_opt.cli.console`
    (which never returns: it ends the process with the command's exit code)."""
    for s in SIGNALS:
        _signal.signal(s, _exit_now)
    from hybrid_opt.cli import console as run

    run()


if __name__ == "__main__":  # pragma: no cover
    console()
