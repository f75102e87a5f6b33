"""Writing results: ``summary.json`` and the CSV files of docs/model.md, each written atomically.

A certified path is written as ``<method>_path.csv``, a path no certificate covers as
``<method>_path_uncertified.csv`` (:func:`path_file_name`), so that a script that picks up
``*_path.csv`` never takes one for a plan; a profile (``<method>_profile.csv``) exists only
for a certified path (:func:`run_files` refuses a run that would write another).

Column units: u dimensionless in [0, 1]; x, y, z and l1..l9 in mm; alpha, beta, gamma in
rad; ratios dimensionless; t in s; v in mm/s; a in mm/s^2; f in N; max_joint_angle_deg in
deg; min_clearance in mm.
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hybrid_opt._runtime.atomic import write_atomic
from hybrid_opt._runtime.jsonable import jsonable
from hybrid_opt.errors import HybridOptError
from hybrid_opt.outputs._joint_outputs import joint_columns, joint_table

if TYPE_CHECKING:
    from hybrid_opt.paths import PlannedPath
    from hybrid_opt.problem import Problem
    from hybrid_opt.results import RunResult
    from hybrid_opt.timing import Profile

__all__ = [
    "FORCE_COLUMNS",
    "JERK_COLUMNS",
    "PATH_COLUMNS",
    "PROFILE_COLUMNS",
    "UNCERTIFIED_PATH_SUFFIX",
    "csv_text",
    "is_plan_file",
    "path_columns",
    "path_file_name",
    "path_table",
    "profile_file_name",
    "read_path_csv",
    "run_files",
    "write_path_csv",
    "write_profile_csv",
    "write_summary",
]

PATH_COLUMNS = (
    ["u", "x", "y", "z", "alpha", "beta", "gamma", "delta_z", "delta_alpha", "delta_beta"]
    + [f"l{i}" for i in range(1, 10)]
    + ["det_hex_ratio", "det_tri_ratio"]
)
PROFILE_COLUMNS = (
    ["t", "u"]
    + [f"l{i}" for i in range(1, 10)]
    + [f"v{i}" for i in range(1, 10)]
    + [f"a{i}" for i in range(1, 10)]
)
#: the static leg forces of a path (N, compression positive), after PATH_COLUMNS where the
#: robot has force limits
FORCE_COLUMNS = [f"f{i}" for i in range(1, 10)]
#: the jerk columns of a jerk-limited profile (mm/s^3), after PROFILE_COLUMNS
JERK_COLUMNS = [f"j{i}" for i in range(1, 10)]
#: how the file name of a path that is not certified ends (after the method's name)
UNCERTIFIED_PATH_SUFFIX = "_path_uncertified.csv"


def path_file_name(method: str, certified: bool) -> str:
    """The file name of a method's path: ``<method>_path.csv`` when ``certified``, else
    ``<method>_path_uncertified.csv`` (never matched by ``*_path.csv``)."""
    return f"{method}_path.csv" if certified else f"{method}{UNCERTIFIED_PATH_SUFFIX}"


def profile_file_name(method: str) -> str:
    """The file name of a method's time profile, ``<method>_profile.csv`` (certified paths
    only)."""
    return f"{method}_profile.csv"


def is_plan_file(name: str) -> bool:
    """Whether ``name`` is a plan file of a run (a method's path or profile CSV): a new run
    into the same folder replaces all of them, so none of an earlier run is left beside its
    summary."""
    return name.endswith(("_path.csv", UNCERTIFIED_PATH_SUFFIX, "_profile.csv"))


def run_files(outcome: RunResult) -> dict[str, dict[str, str | None]]:
    """The files a run's methods go to: ``{method: {"path_file": name, "profile_file": name
    or None}}``, the entries ``summary.json`` records beside each method's results.

    Raises
    ------
    HybridOptError
        A method that is not certified carries a time profile (the pipeline times certified
        paths only, :func:`hybrid_opt.runs.timing_path`): it is never written.
    """
    files: dict[str, dict[str, str | None]] = {}
    for method, run in outcome.runs.items():
        certified = run.result.certified
        timed = run.timing.profile is not None
        if timed and not certified:
            raise HybridOptError(
                f"{method}: a time profile of a path that is not certified "
                f"({run.result.status}); no profile is written for such a path"
            )
        files[method] = {
            "path_file": path_file_name(method, certified),
            "profile_file": profile_file_name(method) if timed else None,
        }
    return files


def csv_text(columns: list[str], rows: np.ndarray) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for row in np.asarray(rows, dtype=float):
        w.writerow([repr(float(x)) for x in row])
    return buf.getvalue()


def path_columns(problem: Problem) -> list[str]:
    """The columns of ``<method>_path.csv``: :data:`PATH_COLUMNS`, then :data:`FORCE_COLUMNS`
    (static leg forces, N) where the robot has force limits, then ``max_joint_angle_deg``
    (deg) where it has joint limits and ``min_clearance`` (mm) where it has a leg diameter
    (:func:`~hybrid_opt.outputs._joint_outputs.joint_columns`)."""
    forces = FORCE_COLUMNS if problem.force_limits is not None else []
    return PATH_COLUMNS + forces + joint_columns(problem)


def path_table(problem: Problem, path: PlannedPath) -> np.ndarray:
    """The rows of ``<method>_path.csv`` for a planned path, shape (N, 21), or (N, 30) with
    the static leg forces (N), then one more column for each of the row's largest joint
    angle (deg) and smallest clearance (mm) where the robot has their data."""
    ev = problem.robot.evaluate(path.poses, path.deltas)
    parts = [path.u, path.poses, path.deltas, ev["legs"], ev["det_hex_ratio"], ev["det_tri_ratio"]]
    if problem.force_limits is not None:
        parts.append(problem.robot.leg_forces(path.poses, path.deltas, problem.load))
    if joint_columns(problem):
        parts.append(joint_table(problem, path.poses, path.deltas))
    return np.column_stack(parts)


def write_path_csv(
    directory: Path, problem: Problem, path: PlannedPath, *, certified: bool
) -> Path:
    """Write a path's CSV (docs/model.md's columns, one row per planning sample):
    ``<method>_path.csv`` when ``certified``, else ``<method>_path_uncertified.csv``
    (:func:`path_file_name`)."""
    target = Path(directory) / path_file_name(path.method, certified)
    write_atomic(target, csv_text(path_columns(problem), path_table(problem, path)))
    return target


def write_profile_csv(directory: Path, method: str, prof: Profile) -> Path:
    """Write ``<method>_profile.csv`` (t s, u, l mm, v mm/s, a mm/s^2, then j1..j9 mm/s^3
    when the profile is jerk-limited and f1..f9 N, the legs' forces under the moving load,
    where the robot has force limits)."""
    target = Path(directory) / profile_file_name(method)
    columns = list(PROFILE_COLUMNS)
    if getattr(prof, "jerks", None) is not None:
        columns += JERK_COLUMNS
    if getattr(prof, "forces", None) is not None:
        columns += FORCE_COLUMNS
    write_atomic(target, csv_text(columns, prof.table()))
    return target


def read_path_csv(file: Path) -> dict[str, np.ndarray]:
    """Read a path (or profile) CSV back: a dict of columns (for tests and replays)."""
    data = np.genfromtxt(file, delimiter=",", names=True)
    return {name: np.asarray(data[name]) for name in data.dtype.names}


def write_summary(
    directory: Path,
    problem_name: str,
    results: dict[str, dict],
    *,
    views: dict[str, str] | None = None,
) -> Path:
    """Write ``summary.json``: ``{"problem": name, "results": {method: {...}}}``, then
    ``"views": {file: "written" | "skipped: <why>" | "not drawn: <error>"}`` when given."""
    target = Path(directory) / "summary.json"
    body: dict = {"problem": problem_name, "results": results}
    if views is not None:
        body["views"] = views
    write_atomic(target, json.dumps(jsonable(body), indent=2) + "\n")
    return target
