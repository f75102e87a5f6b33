"""Writing results: ``summary.json`` and the CSV files of docs/model.md, each written atomically.

A certified path is written as ``<method>_path.csv``, a path no certificate covers as
``<method>_path_uncertified.csv`` (:func:`path_file_name`), so that a script that picks up
``*_path.csv`` never takes one for a plan; a profile (``<method>_profile.csv``) exists only
for a certified path (:func:`run_files` refuses a run that would write another).

Column units: u dimensionless in [0, 1]; x, y, z and l1..l9 in mm; alpha, beta, gamma in
rad; ratios dimensionless; t in s; v in mm/s; a in mm/s^2; f in N; max_joint_angle_deg in
deg; min_clearance in mm. :data:`UNITS` holds them for every column name a CSV of the tool
carries: ``summary.json``'s ``columns`` gives each written CSV's columns with their units
(:func:`column_units`), its ``units`` those of its numeric keys (:func:`summary_units`).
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
    "SUMMARY_UNITS",
    "UNCERTIFIED_PATH_SUFFIX",
    "UNITS",
    "column_units",
    "csv_header",
    "csv_text",
    "is_plan_file",
    "path_columns",
    "path_file_name",
    "path_table",
    "profile_file_name",
    "read_path_csv",
    "run_files",
    "summary_units",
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

#: the unit of every column name a CSV of hybrid_opt carries (``-``: dimensionless, a count,
#: a flag or text), for the ``columns`` map of a folder's JSON (:func:`column_units`)
UNITS: dict[str, str] = {
    "segment": "-",
    "t": "s",
    "u": "-",
    **dict.fromkeys(["x", "y", "z"], "mm"),
    **dict.fromkeys(["alpha", "beta", "gamma"], "rad"),
    **dict.fromkeys(["delta_z", "delta_alpha", "delta_beta"], "-"),
    **{f"l{i}": "mm" for i in range(1, 10)},
    **{f"v{i}": "mm/s" for i in range(1, 10)},
    **{f"a{i}": "mm/s^2" for i in range(1, 10)},
    **{f"j{i}": "mm/s^3" for i in range(1, 10)},
    **{f"f{i}": "N" for i in range(1, 10)},
    "det_hex_ratio": "-",
    "det_tri_ratio": "-",
    "max_joint_angle_deg": "deg",
    "min_clearance": "mm",
    # workspace.csv
    "feasible": "-",
    "verdict": "-",
    **dict.fromkeys(["delta_best", "delta_z_best", "delta_alpha_best", "delta_beta_best"], "-"),
    **dict.fromkeys(
        ["delta_witness", "delta_z_witness", "delta_alpha_witness", "delta_beta_witness"], "-"
    ),
    "margin_best": "-",
    "admissible_fraction": "-",
    "delta_intervals": "-",
    # a batch's results.csv
    **dict.fromkeys(["name", "source", "method", "status", "certified", "reason"], "-"),
    **dict.fromkeys(["timing", "delta_mode"], "-"),
    "min_stroke_margin": "mm",
    **dict.fromkeys(["min_det_hex_ratio", "min_det_tri_ratio"], "-"),
    "max_offset": "mm",
    **dict.fromkeys(["solve_time_s", "duration_s", "wall_s"], "s"),
}

#: the unit of every numeric key of a method's entry in ``summary.json`` (and of a task
#: segment's), for its ``units`` map (:func:`summary_units`); lists (``max_leg_step``,
#: ``max_force``, ``c_off``...) have one unit for all their numbers
SUMMARY_UNITS: dict[str, str] = {
    "min_stroke_margin": "mm",
    "min_det_hex_ratio": "-",
    "min_det_tri_ratio": "-",
    "max_offset": "mm",
    "max_delta_step": "-",
    "max_leg_step": "mm",
    "solve_time_s": "s",
    "samples": "-",
    "dense_points_checked": "-",
    "max_force_ratio": "-",
    "max_force": "N",
    "max_dynamic_force_ratio": "-",
    "force_stretch": "-",
    "max_joint_angle_deg": "deg",
    "min_clearance": "mm",
    "duration_s": "s",
    "duration_naive_s": "s",
    "duration_lower_bound_s": "s",
    "duration_toppra_s": "s",
    "duration_jerk_free_s": "s",
    "toppra_time_s": "s",
    "time_stretch": "-",
    "max_speed_ratio": "-",
    "max_accel_ratio": "-",
    "max_jerk_ratio": "-",
    "max_leg_error_mm": "mm",
    "replay_position_error_mm": "mm",
    "replay_angle_error_rad": "rad",
    "profile_rows": "-",
    "corrected_intervals": "-",
    "correction_rounds": "-",
    "constraint_points": "-",
    "iterations": "-",
    "c_delta": "-",
    "c_off": "mm",
    "detour_samples": "-",
    "first_detour_u": "-",
    "first_repair_u": "-",
    "proof_rejections": "-",
    "serial_repairs": "-",
    "dwell_s": "s",
}


def column_units(files: dict[str, list[str]]) -> dict[str, dict[str, str]]:
    """The ``columns`` map of a folder's JSON: ``{file: {column: unit}}`` for the columns of
    each CSV written (units from :data:`UNITS`; ``-`` dimensionless).

    Parameters
    ----------
    files : dict of str to list of str
        Each CSV's file name and its header's column names, in order.

    Raises
    ------
    HybridOptError
        A column without a unit in :data:`UNITS`.
    """
    out: dict[str, dict[str, str]] = {}
    for name, columns in files.items():
        missing = [c for c in columns if c not in UNITS]
        if missing:
            raise HybridOptError(f"{name}: columns without a unit: {', '.join(missing)}")
        out[name] = {c: UNITS[c] for c in columns}
    return out


def _is_numeric(v: object) -> bool:
    if isinstance(v, list | tuple):
        return len(v) > 0 and all(_is_numeric(x) for x in v)
    return isinstance(v, int | float) and not isinstance(v, bool)


def summary_units(results: dict[str, dict]) -> dict[str, str]:
    """The ``units`` map of ``summary.json``: ``{key: unit}`` for each key of
    :data:`SUMMARY_UNITS` that a method's entry (or one of a task's ``segments``) holds as
    a number, a list of numbers or null."""
    keys: set[str] = set()
    for entry in results.values():
        for item in [entry, *entry.get("segments", [])]:
            if not isinstance(item, dict):
                continue
            keys.update(
                k for k, v in item.items() if k in SUMMARY_UNITS and (v is None or _is_numeric(v))
            )
    return {k: SUMMARY_UNITS[k] for k in sorted(keys)}


def csv_header(file: Path) -> list[str]:
    """The column names of a CSV file's first line."""
    with open(file, newline="") as fh:
        return next(csv.reader(fh), [])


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


#: the columns that hold whole numbers (a task's segment index): written as integers
INTEGER_COLUMNS = frozenset({"segment"})


def csv_text(columns: list[str], rows: np.ndarray) -> str:
    """The CSV text of ``rows`` under the header ``columns``: each number as its shortest
    exact ``repr``, the :data:`INTEGER_COLUMNS` as integers (``0``, not ``0.0``)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    whole = [name in INTEGER_COLUMNS for name in columns]
    for row in np.asarray(rows, dtype=float):
        w.writerow([str(int(x)) if i else repr(float(x)) for x, i in zip(row, whole, strict=True)])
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
    ``"views": {file: "written" | "skipped: <why>" | "not drawn: <error>"}`` when given,
    ``"columns"`` (the unit of each column of each CSV a method's ``path_file`` and
    ``profile_file`` name, read from the files written in ``directory``,
    :func:`column_units`) and ``"units"`` (the unit of each numeric key of the results,
    :func:`summary_units`)."""
    target = Path(directory) / "summary.json"
    body: dict = {"problem": problem_name, "results": results}
    if views is not None:
        body["views"] = views
    written = {
        name: csv_header(Path(directory) / name)
        for entry in results.values()
        for name in (entry.get("path_file"), entry.get("profile_file"))
        if name and (Path(directory) / name).is_file()
    }
    body["columns"] = column_units(written)
    body["units"] = summary_units(results)
    write_atomic(target, json.dumps(jsonable(body), indent=2) + "\n")
    return target
