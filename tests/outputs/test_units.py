"""Units discoverable from the files: every CSV the tool writes has each of its columns in
its folder's JSON ``columns`` map (summary.json, workspace.json, a batch's summary.json),
with exactly the file's columns; summary.json's ``units`` covers its numeric keys."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
import yaml

from conftest import PROBLEMS
from hybrid_opt.cli import main
from hybrid_opt.errors import HybridOptError
from hybrid_opt.outputs import SUMMARY_UNITS, UNITS, column_units, summary_units

ROBOT = str((PROBLEMS / "robots" / "default.yaml").resolve())


def _header(file: Path) -> list[str]:
    with open(file, newline="") as fh:
        return next(csv.reader(fh))


def _assert_columns_match(folder: Path, columns: dict[str, dict[str, str]]) -> None:
    """Every CSV of ``folder`` is in the map with exactly its columns, each with a unit."""
    csvs = sorted(p.name for p in folder.glob("*.csv"))
    assert sorted(columns) == csvs
    for name, units in columns.items():
        header = _header(folder / name)
        assert list(units) == header, name
        assert all(isinstance(u, str) and u for u in units.values()), name


def _numeric(v) -> bool:
    if isinstance(v, list):
        return bool(v) and all(_numeric(x) for x in v)
    return isinstance(v, int | float) and not isinstance(v, bool)


def _assert_units_cover(summary: dict) -> None:
    """``units`` names every numeric key of the results (and of task segments), and no key
    the results do not hold."""
    units = summary["units"]
    held: dict[str, object] = {}
    for entry in summary["results"].values():
        for item in [entry, *entry.get("segments", [])]:
            held.update({k: v for k, v in item.items() if v is not None or k not in held})
    numeric = {k for k, v in held.items() if _numeric(v)}
    assert numeric - set(units) == set()
    assert set(units) - set(held) == set()


def _solve(out: Path, problem: Path, method: str, *extra: str) -> dict:
    rc = main(["solve", str(problem), "--method", method, "--out", str(out), "--no-plots", *extra])
    assert rc in (0, 3, 4)
    return json.loads((out / "summary.json").read_text())


def test_a_solve_folder_maps_every_column_of_its_path_and_profile_files(tmp_path):
    out = tmp_path / "paper"
    summary = _solve(out, PROBLEMS / "paper.yaml", "nominal,optimal")
    cols = summary["columns"]
    assert set(cols) == {"nominal_path_uncertified.csv", "optimal_path.csv", "optimal_profile.csv"}
    _assert_columns_match(out, cols)
    prof = cols["optimal_profile.csv"]
    assert (prof["t"], prof["l1"], prof["v1"], prof["a1"]) == ("s", "mm", "mm/s", "mm/s^2")
    path = cols["optimal_path.csv"]
    assert (path["u"], path["x"], path["alpha"], path["det_hex_ratio"]) == ("-", "mm", "rad", "-")
    _assert_units_cover(summary)
    units = summary["units"]
    assert units["min_stroke_margin"] == "mm"
    assert units["duration_s"] == "s"
    assert units["max_leg_step"] == "mm"


def test_force_and_joint_columns_have_their_units(tmp_path):
    out = tmp_path / "payload"
    summary = _solve(out, PROBLEMS / "payload.yaml", "optimal")
    _assert_columns_match(out, summary["columns"])
    assert summary["columns"]["optimal_path.csv"]["f9"] == "N"
    assert summary["columns"]["optimal_profile.csv"]["f1"] == "N"
    assert summary["units"]["max_force"] == "N"
    assert summary["units"]["max_dynamic_force_ratio"] == "-"
    _assert_units_cover(summary)
    out = tmp_path / "joints"
    summary = _solve(out, PROBLEMS / "joint_limits.yaml", "nominal", "--no-timing")
    path = summary["columns"]["nominal_path_uncertified.csv"]
    assert (path["max_joint_angle_deg"], path["min_clearance"]) == ("deg", "mm")
    _assert_columns_match(out, summary["columns"])
    _assert_units_cover(summary)


def test_a_task_folder_maps_its_segment_column_too(tmp_path):
    data = yaml.safe_load((PROBLEMS / "task_square.yaml").read_text())
    data.update(robot=ROBOT, samples=41)
    problem = tmp_path / "task.yaml"
    problem.write_text(yaml.safe_dump(data))
    out = tmp_path / "task"
    summary = _solve(out, problem, "optimal")
    _assert_columns_match(out, summary["columns"])
    assert summary["columns"]["optimal_profile.csv"]["segment"] == "-"
    assert summary["units"]["dwell_s"] == "s"
    _assert_units_cover(summary)


def test_a_workspace_folder_maps_workspace_csv(tmp_path):
    out = tmp_path / "ws"
    grid = ["--grid", "x=-10:10:3", "y=0", "z=0:20:3"]
    options = ["--no-plots", "--workers", "0", "--delta", "per-freedom", "--deltas", "2"]
    rc = main(["workspace", ROBOT, *grid, "--out", str(out), *options])
    assert rc == 0
    meta = json.loads((out / "workspace.json").read_text())
    _assert_columns_match(out, meta["columns"])
    assert meta["columns"]["workspace.csv"]["x"] == "mm"
    assert meta["columns"]["workspace.csv"]["admissible_fraction"] == "-"


def test_a_batch_folder_maps_results_csv(tmp_path):
    out = tmp_path / "batch"
    options = ["--method", "nominal", "--no-plots", "--workers", "0"]
    rc = main(["batch", str(PROBLEMS / "nominal_ok.yaml"), "--out", str(out), *options])
    assert rc == 0
    summary = json.loads((out / "summary.json").read_text())
    _assert_columns_match(out, summary["columns"])
    units = summary["columns"]["results.csv"]
    assert (units["min_stroke_margin"], units["wall_s"], units["certified"]) == ("mm", "s", "-")


def test_a_column_without_a_unit_is_refused():
    with pytest.raises(HybridOptError, match="columns without a unit: speed"):
        column_units({"x.csv": ["t", "speed"]})
    assert column_units({"x.csv": ["t", "j3"]}) == {"x.csv": {"t": "s", "j3": "mm/s^3"}}


def test_summary_units_names_only_numeric_keys_held():
    results = {"a": {"status": "ok", "duration_s": None, "max_force": [1.0, 2.0], "reason": ""}}
    assert summary_units(results) == {"duration_s": "s", "max_force": "N"}
    assert set(summary_units(results)) <= set(SUMMARY_UNITS)
    assert UNITS["min_clearance"] == SUMMARY_UNITS["min_clearance"] == "mm"
