"""The planned path a file is compared with: the method its name gives, the project's own
curve of that method (from its path CSV and the ``summary.json`` beside it), and, for a
profile, the reference its replayed poses are held to with its tolerance.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hybrid_opt.errors import InputError
from hybrid_opt.runs._verifier_table import DELTA, POSE, Table, read_table
from hybrid_opt.runs._verifier_tolerances import POSE_TOL_CURVE, POSE_TOL_SAMPLES

if TYPE_CHECKING:
    from hybrid_opt.problem import Problem
    from hybrid_opt.runs._verifier_log import _Log

__all__ = ["METHODS"]

#: the methods whose files (``<method>_path.csv``, ``<method>_profile.csv``) may be the
#: project's own
METHODS = ("nominal", "greedy", "optimal", "optimal_fast")


def _method_of(file: Path, kind: str) -> str | None:
    """The method a file of the project is named after (``optimal_path.csv``,
    ``nominal_path_uncertified.csv``, ``optimal_profile.csv``), or None."""
    tails = ("_path", "_path_uncertified") if kind == "path" else ("_profile",)
    stem = file.stem
    for tail in tails:
        if stem.endswith(tail) and stem[: -len(tail)] in METHODS:
            return stem[: -len(tail)]
    return None


def _summary_entry(directory: Path, method: str, log: _Log) -> dict | None:
    file = directory / "summary.json"
    if not file.is_file():
        return None
    try:
        entry = json.loads(file.read_text())["results"][method]
    except (OSError, ValueError, KeyError, TypeError):
        log.note(f"{file} does not describe the {method} path: not used")
        return None
    return entry if isinstance(entry, dict) else None


def _planned_curve(problem: Problem, method: str, path_rows: Table, entry, timed: bool, log):
    """The project's own curve of a method through its path CSV's rows (``timed``: the one
    its profile follows: the greedy samples' spline), or None with a note; ``(curve,
    label)``, ``curve(u) -> (poses, deltas)``."""
    from hybrid_opt.paths import (
        OffsetFunction,
        PlannedPath,
        SplineFunction,
        nominal_of,
        offset_path,
    )

    u = path_rows.values["u"]
    poses, deltas = path_rows.stack(POSE), path_rows.stack(DELTA)
    nominal = nominal_of(problem)
    if method == "nominal":
        d0 = deltas[:1]

        def curve(uu):
            return nominal.poses(uu), np.repeat(d0, len(np.atleast_1d(uu)), axis=0)

        label = "the nominal path (constant Delta)"
    elif method == "greedy":
        off = poses[:, :3] - nominal.poses(u)[:, :3]

        def curve(uu):
            p = nominal.poses(uu)
            p[:, :3] += np.column_stack([np.interp(uu, u, off[:, k]) for k in range(3)])
            return p, np.column_stack([np.interp(uu, u, deltas[:, k]) for k in range(3)])

        label = "the greedy path (linear in offset and Delta)"
        if timed:
            from hybrid_opt.planners import timed_greedy_path

            greedy = PlannedPath("greedy", u, poses, deltas, curve)
            smooth = timed_greedy_path(problem, greedy).path  # the refined spline it was timed on
            curve, label = smooth.curve, "the greedy samples' spline (the timed path)"
    elif entry is not None and "c_delta" in entry and "c_off" in entry:
        c_delta = np.asarray(entry["c_delta"], dtype=float)
        c_off = np.asarray(entry["c_off"], dtype=float)
        delta_fn = SplineFunction(c_delta)

        def delta(uu, k):
            d = delta_fn(uu, k)
            return d if d.shape[1] == 3 else np.repeat(d, 3, axis=1)

        path = offset_path(problem, method, u, OffsetFunction(c_off, problem.via_u), delta)
        curve, label = path.curve, f"the {method} planner's splines (summary.json)"
    else:
        return None
    p, d = curve(u)
    err_p, err_d = float(np.max(np.abs(p - poses))), float(np.max(np.abs(d - deltas)))
    if err_p > 1e-8 or err_d > 1e-9:
        log.note(
            f"{label} does not pass through the path CSV's rows (pose {err_p:.3g}, Delta "
            f"{err_d:.3g} away): the file is not the project's own; not used"
        )
        return None
    return curve, label


def _reference(problem, table: Table, beside: Path | None, method, log):
    """The planned path's poses and Deltas at u, and the tolerance of a replay against it:
    the project's own curve, or a cubic spline through the path CSV's samples."""
    if beside is None:
        return None
    try:
        rows = read_table(beside)
    except InputError as exc:
        log.note(f"the planned path is not read ({exc}): no pose error")
        return None
    if rows.kind != "path":
        log.note(f"{beside} is not a path CSV: no pose error")
        return None
    entry = _summary_entry(beside.parent, method, log) if method else None
    return _reference_of(problem, rows, entry, method, log, beside)


def _reference_of(problem, rows: Table, entry, method, log, beside=None):
    """:func:`_reference` from the planned path's rows and its ``summary.json`` entry."""
    beside = rows.file if beside is None else beside
    planned = _planned_curve(problem, method, rows, entry, True, log) if method else None
    if planned is not None:
        return planned[0], POSE_TOL_CURVE, planned[1]
    from scipy.interpolate import CubicSpline

    from hybrid_opt.paths import nominal_of

    pu = rows.values["u"]
    if len(pu) < 4 or np.any(np.diff(pu) <= 0):
        log.note(f"{beside}: u not increasing over 4 rows or more: no pose error")
        return None
    nominal = nominal_of(problem)
    dev = CubicSpline(pu, rows.stack(POSE) - nominal.poses(pu))
    dd = CubicSpline(pu, rows.stack(DELTA))

    def curve(uu):
        return nominal.poses(uu) + dev(uu), dd(uu)

    return curve, POSE_TOL_SAMPLES, f"a cubic spline through {beside.name}'s samples"
