"""What :func:`~hybrid_opt.runs.verify` returns: the report of a verification, its checks
and its first failure, and the command line's account of it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["VerifyCheck", "VerifyFailure", "VerifyReport"]


@dataclass(frozen=True)
class VerifyFailure:
    """Where a file first breaks a check.

    Attributes
    ----------
    row : int
        The data row (0 = the first row after the header); for a check between rows or over
        a window of rows, its first row.
    t : float or None
        Time, s (profiles).
    u : float or None
        Path parameter.
    leg : int or None
        Leg 1..9; the joint (1..18, :data:`~hybrid_opt.kinematics.JOINT_NAMES`) of a
        ``joint_angle``, the pair (1..18, :data:`~hybrid_opt.kinematics.PAIRS`) of a
        ``clearance``; None for a measure of the whole robot.
    measure : str
        What breaks (docs/verify.md lists them): e.g. ``stroke_max``, ``speed``, ``v``,
        ``det_hex_ratio``, ``clock``, ``position_error``.
    value, limit : float
        In the measure's unit (mm, mm/s, mm/s^2, mm/s^3, N, rad, s or dimensionless).
    message : str
        One line: where, what, by how much.
    position : float
        Its place along the file (row index; between rows k and k + 1: k plus the fraction).
    """

    row: int
    t: float | None
    u: float | None
    leg: int | None
    measure: str
    value: float
    limit: float
    message: str
    position: float = field(default=0.0, repr=False)


@dataclass(frozen=True)
class VerifyCheck:
    """One check run over a file: its name, the points it evaluated, how many failed, and
    what it found (``detail``)."""

    name: str
    points: int
    failures: int
    detail: str = ""


@dataclass(frozen=True)
class VerifyReport:
    """The outcome of :func:`verify`.

    Attributes
    ----------
    file : str
    kind : str
        ``"path"`` or ``"profile"``.
    problem : str
        The problem's name.
    rows : int
    passed : bool
    first_failure : VerifyFailure or None
        The earliest failure along the file (None when it passed).
    checks : tuple of VerifyCheck
        Every check run, in order.
    notes : tuple of str
        What was not checked and why, and findings that are not failures (an off-clock last
        row).
    """

    file: str
    kind: str
    problem: str
    rows: int
    passed: bool
    first_failure: VerifyFailure | None
    checks: tuple[VerifyCheck, ...]
    notes: tuple[str, ...]

    @property
    def exit_code(self) -> int:
        """The command line's: 0 passed, 3 failed."""
        return 0 if self.passed else 3

    def lines(self) -> list[str]:
        """The command line's account: ``PASS: ...`` or ``FAIL: <first failure>``, then a
        line per check and per note."""
        what = f"{self.kind} CSV, {self.rows} rows, problem {self.problem}"
        failing = sum(1 for c in self.checks if c.failures)
        if self.passed:
            head = [f"PASS: {self.file}: every check holds ({what})"]
        else:
            head = [
                f"FAIL: {self.file}: {self.first_failure.message}",
                f"  ({what}: {failing} of {len(self.checks)} checks fail)",
            ]
        out = head
        for c in self.checks:
            bad = f"; {c.failures} failing" if c.failures else ""
            detail = f"; {c.detail}" if c.detail else ""
            out.append(f"  {c.name}: {c.points} points{bad}{detail}")
        out += [f"  note: {n}" for n in self.notes]
        return out
