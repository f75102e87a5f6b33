"""Verify a file before it goes to the machine: a path or profile CSV re-checked against a
problem from its numbers alone (``hybrid-opt verify PROBLEM FILE.csv``, :func:`verify`).

The file may come from any source (a user's own CSV with the same columns, docs/model.md);
what the planner claims is not trusted. Its kind is read from the header (a profile has a
``t`` column). docs/verify.md lists every check and its tolerance; in short:

- **Path CSV** (``u, x..gamma, delta_z..delta_beta, l1..l9``, and the optional columns):
  the legs within their strokes; every written column agreeing with the model at the row's
  pose and Delta; the singularity-free condition (:func:`hybrid_opt.certify.check_poses`)
  at every row; between rows, as a controller joins them, linear in leg space (``factor``
  points a gap, taken back to poses by forward kinematics from the row's pose) and, when
  the file is the project's own (``summary.json`` beside it), on the planner's own curve.
- **Profile CSV** (``t, u, l1..l9, v1..v9, a1..a9`` [``j1..j9``] [``f1..f9``]): the rows on
  the ``k / timing.rate_hz`` clock (an off-clock last row, the exact end of the motion, is
  a note); the legs within their strokes; the v, a, j and f columns within their limits;
  under linear interpolation between rows the speeds, accelerations and jerks (the divided
  differences of the legs in time) within them; each row's legs replayed through forward
  kinematics, each from the previous row's pose as a controller would, against the planned
  path (the ``<method>_path.csv`` beside it) and through the singularity-free condition,
  at the rows and between them; with force limits, the forces recomputed from the replayed
  motion by finite differences.

Every row is checked; the first failure is the earliest along the file (a gap between
rows k and k + 1 lies after row k), with the checks' order breaking ties. A task's CSV (a
``segment`` column) is checked against its task, segment by segment
(:mod:`._verifier_task`).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from hybrid_opt.errors import InputError
from hybrid_opt.runs._verifier_curve import _method_of, _planned_curve, _summary_entry
from hybrid_opt.runs._verifier_log import _Log
from hybrid_opt.runs._verifier_path import _verify_path
from hybrid_opt.runs._verifier_profile import _verify_profile
from hybrid_opt.runs._verifier_report import VerifyReport
from hybrid_opt.runs._verifier_table import read_table
from hybrid_opt.runs._verifier_task import verify_task_file

if TYPE_CHECKING:
    from hybrid_opt.problem import Problem, Task

__all__ = ["verify"]


def _problem_of(problem) -> Problem | Task:
    """The problem, or the task of several segments (or with dwells), a file is for."""
    if not isinstance(problem, str | Path):
        return problem
    from hybrid_opt.problem import load_task

    task = load_task(problem)
    return task if not task.is_single else task.segments[0]


def verify(problem, file, *, path_csv=None, factor: int = 10) -> VerifyReport:
    """Re-check a path or profile CSV against a problem, from the file's numbers alone.

    Parameters
    ----------
    problem : Problem or Task or str or Path
        The problem or task (or its YAML file) the file is for: its robot, margins, limits
        and ``timing.rate_hz``. A task's file (a ``segment`` column) is checked segment by
        segment, each against its own problem, and at its stops.
    file : str or Path
        A ``<method>_path.csv`` or ``<method>_profile.csv`` (docs/model.md's columns), from
        hybrid_opt or any other source; the kind is read from the header.
    path_csv : str or Path, optional
        For a profile: the planned path's CSV to compare the replayed poses with (default:
        ``<method>_path.csv`` beside a ``<method>_profile.csv``, when it exists). A
        ``summary.json`` beside it that describes the method's curve makes the comparison
        exact (the project's own files); otherwise a cubic spline through its samples.
    factor : int
        Points a gap between rows, less one, are checked (>= 2; 10: nine points a gap).

    Returns
    -------
    VerifyReport

    Raises
    ------
    InputError
        A missing or unreadable file, a CSV of another layout (the message names the file
        and what is missing), a task's CSV against a problem or a problem's against a
        task, a bad problem file, or ``factor`` < 2.
    """
    if isinstance(factor, bool) or not isinstance(factor, int) or factor < 2:
        raise InputError(f"verify: factor must be an integer >= 2, got {factor!r}")
    prob = _problem_of(problem)
    file = Path(file)
    log = _Log()
    if hasattr(prob, "segments"):  # a task: each segment against its own problem
        head = read_table(file, task=True)
        method = _method_of(file, head.kind)
        table = verify_task_file(prob, file, log, factor, path_csv, method)
        return _report(file, table, prob.name, log)
    table = read_table(file)
    if table.ignored:
        log.note(f"columns of neither layout, not checked: {', '.join(table.ignored[:8])}")
    method = _method_of(file, table.kind)
    if table.kind == "path":
        entry = _summary_entry(file.parent, method, log) if method else None
        planned = _planned_curve(prob, method, table, entry, False, log) if method else None
        if planned is None and (entry is None or method is None):
            log.note("no planner's curve for this file: between rows in leg space only")
        _verify_path(prob, table, log, factor, planned)
    else:
        beside = Path(path_csv) if path_csv is not None else None
        if beside is None and method:
            candidate = file.with_name(f"{method}_path.csv")
            beside = candidate if candidate.is_file() else None
        _verify_profile(prob, table, log, factor, beside, method)
    return _report(file, table, prob.name, log)


def _report(file: Path, table, name: str, log: _Log) -> VerifyReport:
    first = log.first()
    return VerifyReport(
        file=str(file),
        kind=table.kind,
        problem=name,
        rows=table.rows,
        passed=first is None,
        first_failure=first,
        checks=tuple(log.checks),
        notes=tuple(log.notes),
    )
