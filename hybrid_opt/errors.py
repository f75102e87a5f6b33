"""One exception hierarchy; each message says what is wrong and what to do about it."""

from __future__ import annotations


class HybridOptError(Exception):
    """Base class of every error hybrid_opt raises on purpose."""

    exit_code = 1


class InputError(HybridOptError, ValueError):
    """Bad input: a problem or robot file, an argument or an array of the wrong shape.

    The CLI prints the message on one line and exits with code 2.
    """

    exit_code = 2


class ProblemFileError(InputError):
    """A problem or robot file that does not follow docs/model.md.

    Parameters
    ----------
    path : str
        The file.
    field : str
        Dotted name of the offending field (``margins.det_hex_ratio``), or ``""`` for the
        file as a whole.
    message : str
        What is wrong with it.
    """

    def __init__(self, path: str, field: str, message: str):
        self.path = str(path)
        self.field = field
        self.message = message
        where = f"{self.path}: {field}: " if field else f"{self.path}: "
        super().__init__(where + message)


class TimingError(HybridOptError):
    """Time-parameterisation (TOPP-RA) failed or produced a profile that broke a limit."""


class KinematicsError(HybridOptError):
    """Forward kinematics did not converge from the given initial guess."""


class WorkersError(HybridOptError):
    """Worker processes ended before their work was done: one was killed (out of memory, a
    signal) or could not start (a script that starts them must do so under ``if __name__ ==
    "__main__":``, as they start by importing the main module). Nothing is written."""


class Interrupted(KeyboardInterrupt):
    """The run was stopped by a signal (SIGINT, SIGTERM or SIGHUP).

    A ``KeyboardInterrupt``, so that no ``except Exception`` swallows it; a solver stopped
    by it never yields a result. The CLI exits with ``128 + signum`` (130 for SIGINT, 143
    for SIGTERM) and leaves the earlier outputs as they were.
    """

    def __init__(self, signum: int):
        import signal

        self.signum = int(signum)
        self.exit_code = 128 + self.signum
        try:
            self.signame = signal.Signals(self.signum).name
        except ValueError:
            self.signame = f"signal {self.signum}"
        super().__init__(f"interrupted by {self.signame}")
