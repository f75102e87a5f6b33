"""Progress of a batch on stderr: a tqdm bar on a terminal, plain lines elsewhere.

The bar shows done/total, the problems certified so far, those not certified, the errors
and tqdm's ETA. When stderr is not a terminal (a log file, CI, a pipe) each finished
problem is one line instead, ``[3/12] paper: certified (2.1 s); certified 3, not certified
0, errors 0, ETA 0:00:12``, so a log never fills with carriage returns.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from typing import TextIO

__all__ = ["Progress", "ProgressCounts"]


@dataclass
class ProgressCounts:
    """Running counts of a batch (problems, not rows)."""

    done: int = 0
    certified: int = 0
    not_certified: int = 0
    errors: int = 0


def _clock(seconds: float) -> str:
    s = max(0, round(seconds))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"


@dataclass
class Progress:
    """A progress display for ``total`` problems, ``skipped`` of which were already done.

    Parameters
    ----------
    total : int
        Problems in the batch, including the skipped ones.
    skipped : int
        Problems done by an earlier run (``--resume``); counted as done, not in the ETA.
    stream : file, optional
        Where to write (stderr).
    bar : bool or None
        Force the tqdm bar on (True) or off (False); None: a bar when ``stream`` is a TTY.
    """

    total: int
    skipped: int = 0
    stream: TextIO | None = None
    bar: bool | None = None
    counts: ProgressCounts = field(default_factory=ProgressCounts)
    _t0: float = field(default_factory=time.monotonic)
    _tqdm: object = None

    def __post_init__(self):
        self.stream = self.stream or sys.stderr
        self.counts.done = self.skipped
        use_bar = self.bar if self.bar is not None else _isatty(self.stream)
        if use_bar:
            from tqdm import tqdm

            self._tqdm = tqdm(
                total=self.total,
                initial=self.skipped,
                file=self.stream,
                unit="problem",
                dynamic_ncols=True,
                smoothing=0.1,
            )
            self._tqdm.set_postfix_str(self._postfix())

    def _postfix(self) -> str:
        c = self.counts
        return f"certified {c.certified}, not certified {c.not_certified}, errors {c.errors}"

    def eta_s(self) -> float | None:
        """Seconds left at the rate of the problems run so far (None before the first)."""
        ran = self.counts.done - self.skipped
        if ran <= 0:
            return None
        rate = ran / max(time.monotonic() - self._t0, 1e-9)
        return (self.total - self.counts.done) / rate

    def update(self, name: str, verdict: str, wall_s: float) -> None:
        """Count one finished problem.

        Parameters
        ----------
        name : str
            Its name in the batch.
        verdict : {"certified", "not_certified", "input_error", "error"}
        wall_s : float
            Its run time, s.
        """
        c = self.counts
        c.done += 1
        if verdict == "certified":
            c.certified += 1
        elif verdict in ("error", "input_error"):
            c.errors += 1
        else:
            c.not_certified += 1
        if self._tqdm is not None:
            self._tqdm.set_postfix_str(self._postfix(), refresh=False)
            self._tqdm.update(1)
            return
        eta = self.eta_s()
        line = (
            f"[{c.done}/{self.total}] {name}: {verdict.replace('_', ' ')} ({wall_s:.1f} s); "
            f"{self._postfix()}, ETA {_clock(eta) if eta is not None else '?'}"
        )
        try:
            print(line, file=self.stream, flush=True)
        except (BrokenPipeError, OSError):
            pass

    def close(self) -> None:
        """Finish the bar (plain lines need nothing)."""
        if self._tqdm is not None:
            self._tqdm.close()
            self._tqdm = None


def _isatty(stream) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError, OSError):
        return False
