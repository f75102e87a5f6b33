"""The joint-angle and leg-clearance outputs: the path CSV's ``max_joint_angle_deg`` and
``min_clearance``, the summary's figures of the dense check, the comparison table's rows,
report.html's limiting joint and pair, and animation.html's cylinders and closest pair; none
of them without the robot's data.

The run: problems/nominal_ok.yaml on the default robot with ``joints: {max_angle_deg: 40,
tripod_upper: 5}`` and ``legs: {diameter: 20}``, ``margins: {clearance: 2}`` (its nominal path
reaches 12.6 deg at a platform joint, 3.4 deg at an upper tripod joint, and a clearance of
32.09 mm: certified and timed). Every figure is re-derived from the written files with
:meth:`Robot.joint_angles` and :meth:`Robot.leg_pair_distances`. Units: mm, deg, rad.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

import hybrid_opt as ho
from conftest import PROBLEMS
from hybrid_opt.certify import check_poses, dense_u
from hybrid_opt.kinematics import JOINT_NAMES, PAIRS
from hybrid_opt.outputs import comparison_rows, path_columns
from hybrid_opt.outputs._animation import TRACES, figure_dict
from hybrid_opt.outputs._animation_page import PAGE_SCRIPT, PAGE_SOURCE, script_variant
from hybrid_opt.outputs._files import PATH_COLUMNS, read_path_csv
from hybrid_opt.outputs._scene import (
    animated_methods,
    closest_points,
    cylinder_mesh,
    leg_axes,
    timed_path,
)
from hybrid_opt.outputs._views import write_views

DIAMETER, CLEARANCE = 20.0, 2.0
JOINT_KEYS = ("max_joint_angle_deg", "max_joint_angle_at", "limiting_joint")
PAIR_KEYS = ("min_clearance", "limiting_pair")
JOINT_ROWS = {
    "max joint angle (deg)",
    "joint angle reserve (deg)",
    "min clearance (mm)",
    "clearance reserve (mm)",
}


def _copy(tmp_path, *, joints: str | None, diameter: float | None, problem="nominal_ok.yaml"):
    """problems/<problem> and its robot copied into tmp_path with the joint limits and the
    leg diameter added (None: left out), and margins.clearance 2 mm with a diameter."""
    (tmp_path / "robots").mkdir(parents=True, exist_ok=True)
    robot = (PROBLEMS / "robots" / "default.yaml").read_text()
    legs = "legs: {min: 226.11, max: 326.11}"
    assert legs in robot
    if diameter is not None:
        robot = robot.replace(legs, f"legs: {{min: 226.11, max: 326.11, diameter: {diameter:g}}}")
    if joints is not None:
        robot += f"joints: {joints}\n"
    (tmp_path / "robots" / "default.yaml").write_text(robot)
    text = (PROBLEMS / problem).read_text()
    if diameter is not None:
        text += f"margins: {{clearance: {CLEARANCE:g}}}\n"
    (tmp_path / problem).write_text(text)
    return tmp_path / problem


def _page_data(page: str) -> dict:
    return json.loads(re.search(r'id="hv-data">(.*?)</script>', page, re.S).group(1))


def _run(folder, problem):
    """The nominal method, timed, its files and views (no figures): (outcome, summary)."""
    outcome = ho.run(problem, ["nominal"], out=folder, plots=False)
    write_views(folder, outcome)
    return outcome, json.loads((folder / "summary.json").read_text())["results"]["nominal"]


@pytest.fixture(scope="module")
def joint_run(tmp_path_factory):
    base = tmp_path_factory.mktemp("joints")
    file = _copy(base / "in", joints="{max_angle_deg: 40, tripod_upper: 5}", diameter=DIAMETER)
    problem = ho.load_problem(file)
    outcome, summary = _run(base / "out", problem)
    return problem, outcome, base / "out", summary


@pytest.fixture(scope="module")
def plain_run(tmp_path_factory):
    """The same run on the robot without joint limits nor diameter."""
    base = tmp_path_factory.mktemp("plain")
    problem = ho.load_problem(_copy(base / "in", joints=None, diameter=None))
    outcome, summary = _run(base / "out", problem)
    return problem, outcome, base / "out", summary


def test_the_run_is_certified_within_the_limits(joint_run):
    problem, outcome, _, summary = joint_run
    assert problem.clearance_limit == DIAMETER + CLEARANCE
    assert np.rad2deg(problem.joint_limits[15:]) == pytest.approx([5.0] * 3)
    assert np.rad2deg(problem.joint_limits[:15]) == pytest.approx([40.0] * 15)
    assert summary["certified"] and outcome.runs["nominal"].timing.profile is not None


def test_path_csv_columns_are_the_rows_figures(joint_run):
    """Each row's largest joint angle (deg) and smallest clearance (mm), recomputed from the
    CSV's own poses and deltas."""
    problem, _, out, _ = joint_run
    header = (out / "nominal_path.csv").read_text().splitlines()[0].split(",")
    assert header == [*PATH_COLUMNS, "max_joint_angle_deg", "min_clearance"]
    csv = read_path_csv(out / "nominal_path.csv")
    poses = np.column_stack([csv[c] for c in ("x", "y", "z", "alpha", "beta", "gamma")])
    deltas = np.column_stack([csv[c] for c in ("delta_z", "delta_alpha", "delta_beta")])
    robot = problem.robot
    angles = np.rad2deg(robot.joint_angles(poses, deltas).max(axis=1))
    clear = robot.leg_pair_distances(poses, deltas).min(axis=1) - DIAMETER
    np.testing.assert_allclose(csv["max_joint_angle_deg"], angles, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(csv["min_clearance"], clear, rtol=1e-12, atol=1e-12)
    # at home (the start) no joint is tilted, and the closest axes are those of legs 1-2,
    # whose base joints lie at -10 and 10 deg on the 150 mm circle: a chord of 300 sin 10 deg
    assert csv["max_joint_angle_deg"][0] == pytest.approx(0.0, abs=1e-9)
    assert csv["min_clearance"][0] == pytest.approx(300 * np.sin(np.deg2rad(10)) - DIAMETER)
    assert 10.0 < csv["max_joint_angle_deg"].max() < 15.0


def test_summary_figures_are_the_dense_checks(joint_run):
    """max/min over the certificate's dense grid (10 times the samples), and the joint of
    the smallest reserve: an upper tripod joint (limit 5 deg), not the platform joint of the
    largest angle."""
    problem, outcome, _, summary = joint_run
    path = outcome.runs["nominal"].result.path
    u = dense_u(len(path.u))
    assert summary["dense_points_checked"] == len(u) == 10 * (len(path.u) - 1) + 1
    chk = check_poses(problem, *path.curve(u))
    angles, clear = chk.joint_angles, chk.clearances
    assert summary["max_joint_angle_deg"] == pytest.approx(np.rad2deg(angles.max()), abs=1e-12)
    assert summary["min_clearance"] == pytest.approx(clear.min(), abs=1e-12)
    i, k = np.unravel_index(np.argmax(angles), angles.shape)
    top = summary["max_joint_angle_at"]
    assert (top["joint"], top["index"], top["u"]) == (JOINT_NAMES[k], k + 1, u[i])
    assert top["joint"].startswith("hexapod") and top["limit_deg"] == pytest.approx(40.0)
    reserve = np.rad2deg(problem.joint_limits[None, :] - angles)
    i, k = np.unravel_index(np.argmin(reserve), reserve.shape)
    low = summary["limiting_joint"]
    assert (low["joint"], low["index"], low["u"]) == (JOINT_NAMES[k], k + 1, u[i])
    assert low["joint"].startswith("tripod upper") and low["limit_deg"] == pytest.approx(5.0)
    assert low["reserve_deg"] == pytest.approx(low["limit_deg"] - low["angle_deg"], abs=1e-9)
    assert low["reserve_deg"] == pytest.approx(reserve.min(), abs=1e-9)
    assert 0 < low["reserve_deg"] < 40.0 - top["angle_deg"]
    i, k = np.unravel_index(np.argmin(clear), clear.shape)
    pair = summary["limiting_pair"]
    assert pair["pair"] == f"{PAIRS[k][0]}-{PAIRS[k][1]}" and pair["u"] == u[i]
    assert pair["margin"] == CLEARANCE
    assert pair["reserve"] == pytest.approx(summary["min_clearance"] - CLEARANCE, abs=1e-12)


def test_table_rows_hold_the_figures_and_the_proofs_reserves(joint_run):
    _, _, _, summary = joint_run
    _, rows = comparison_rows({"nominal": summary})
    cells = {label: c[0] for label, c in rows}
    assert JOINT_ROWS <= set(cells)
    assert cells["max joint angle (deg)"] == f"{summary['max_joint_angle_deg']:.2f}"
    assert cells["min clearance (mm)"] == f"{summary['min_clearance']:.3f}"
    lb = summary["certificate"]["min_lower_bound"]
    assert cells["joint angle reserve (deg)"] == f"{np.rad2deg(lb['joint_angle']):.2f}"
    assert cells["clearance reserve (mm)"] == f"{lb['clearance']:.3f}"
    # a proven lower bound is never above the true margin over the dense grid
    assert lb["joint_angle"] <= np.deg2rad(summary["limiting_joint"]["reserve_deg"]) + 1e-12
    assert lb["clearance"] <= summary["limiting_pair"]["reserve"] + 1e-9


def test_report_names_the_limiting_joint_and_pair(joint_run):
    _problem, _, out, summary = joint_run
    page = (out / "report.html").read_text()
    top, low, pair = (summary[k] for k in ("max_joint_angle_at", "limiting_joint", "limiting_pair"))
    joint = re.search(r"<li id='limiting-joint-nominal' class='ok'>(.*?)</li>", page).group(1)
    assert joint.startswith(f"largest joint angle: {top['joint']} (joint {top['index']}) ")
    assert f"{top['angle_deg']:.2f} deg against its limit of 40.00 deg" in joint
    assert f"{40.0 - top['angle_deg']:.2f} deg within it" in joint
    assert (
        f"nearest its limit: {low['joint']} (joint {low['index']}) at u = {low['u']:.3f}" in joint
    )
    assert f"{low['reserve_deg']:.2f} deg within it" in joint
    legs = re.search(r"<li id='limiting-pair-nominal' class='ok'>(.*?)</li>", page).group(1)
    assert legs.startswith(f"closest legs: {pair['pair']} at u = {pair['u']:.3f}: clearance ")
    assert f"{summary['min_clearance']:.3f} mm" in legs and "margin of 2.000 mm" in legs
    assert "<tr><th>leg diameter (mm)</th><td>20</td></tr>" in page
    assert "<tr><th>clearance margin (mm)</th><td>2</td></tr>" in page
    assert "joint_angle " in page and " rad, clearance " in page  # the proof's bounds, units


def test_animation_draws_cylinders_and_the_closest_pair(joint_run):
    """The cylinders' vertices lie at the radius from the legs' axes; each frame's closest
    pair and clearance are those of the kinematics at the frame's u, and the marked segment
    is as long as the pair's axis distance."""
    problem, outcome, out, _ = joint_run
    page = (out / "animation.html").read_text()
    data = _page_data(page)
    assert data["cylinders"]["diameter"] == DIAMETER and data["cylinders"]["margin"] == CLEARANCE
    assert data["traces"] == {**TRACES, "cylinders": 11, "closest": 12}
    mesh = data["figure"]["data"][11]
    assert mesh["type"] == "mesh3d" and len(mesh["x"]) == 9 * 2 * data["cylinders"]["sides"]
    frames, _ = animated_methods(outcome)
    f = frames["nominal"]
    starts, ends = leg_axes(f.points)
    vertices = np.column_stack([mesh["x"], mesh["y"], mesh["z"]]).reshape(9, -1, 3)
    axis = (ends[0] - starts[0]) / np.linalg.norm(ends[0] - starts[0], axis=1)[:, None]
    rel = vertices - starts[0][:, None, :]
    off = rel - np.einsum("lvj,lj->lv", rel, axis)[..., None] * axis[:, None, :]
    np.testing.assert_allclose(np.linalg.norm(off, axis=2), DIAMETER / 2, atol=0.02)  # 0.01 mm
    np.testing.assert_allclose(
        cylinder_mesh(starts[0], ends[0], DIAMETER), vertices.reshape(-1, 3), atol=0.006
    )
    m = data["methods"]["nominal"]
    path = timed_path(problem, outcome.runs["nominal"].result.path)
    dist = problem.robot.leg_pair_distances(*path.curve(f.u))
    np.testing.assert_allclose(m["clearance"], dist.min(axis=1) - DIAMETER, atol=5e-4 + 1e-12)
    assert m["pair"] == (np.argmin(dist, axis=1) + 1).tolist()
    seg = np.asarray(m["closest"]).reshape(-1, 2, 3)
    np.testing.assert_allclose(
        np.linalg.norm(seg[:, 0] - seg[:, 1], axis=1), dist.min(axis=1), atol=0.02
    )
    assert script_variant(PAGE_SOURCE, False, cylinders=True) in page
    assert "/*" not in script_variant(PAGE_SOURCE, False, cylinders=True)
    assert "20 mm diameter" in page and "closest legs" in page
    go = pytest.importorskip("plotly.graph_objects")
    fig = go.Figure(figure_dict(problem, frames))
    assert fig.data[11].type == "mesh3d" and fig.data[12].name == "closest legs"


def test_closest_points_are_the_segments_distance():
    """Their distance is the kinematics' segment distance (the clearance's), and never above
    that of any pair of points of a fine search over one segment (each point's best on the
    other exactly)."""
    from hybrid_opt.kinematics._joints import NUMPY_SELECT, segment_distance_sq

    rng = np.random.default_rng(7)
    p0, p1, q0, q1 = (rng.normal(size=(400, 3)) for _ in range(4))
    p1[:20] = p0[:20] + 0.5 * (q1[:20] - q0[:20])  # parallel pairs too
    p, q = closest_points(p0, p1, q0, q1)
    d = np.linalg.norm(p - q, axis=1)
    v = q1 - q0
    exact = segment_distance_sq(NUMPY_SELECT, tuple((p0 - q0).T), tuple((p1 - p0).T), tuple(v.T))
    np.testing.assert_allclose(d, np.sqrt(exact), rtol=0, atol=1e-12)
    best = np.full(len(d), np.inf)
    for s in np.linspace(0, 1, 2001):
        a = p0 + s * (p1 - p0)
        t = np.clip(np.einsum("ij,ij->i", a - q0, v) / np.einsum("ij,ij->i", v, v), 0, 1)
        best = np.minimum(best, np.linalg.norm(a - q0 - t[:, None] * v, axis=1))
    assert np.all(d <= best + 1e-12)
    np.testing.assert_allclose(d, best, atol=1e-4)


def test_without_the_data_no_joint_output(plain_run, tmp_path):
    """No column, summary key, table row, report line, page data or trace of the joints or
    the clearance without joint limits and diameter; each column only with its own data."""
    _problem, _, out, summary = plain_run
    assert (out / "nominal_path.csv").read_text().splitlines()[0].split(",") == PATH_COLUMNS
    assert not set(JOINT_KEYS + PAIR_KEYS) & set(summary)
    assert not {"joint_angle", "clearance"} & set(summary["certificate"]["min_lower_bound"])
    _, rows = comparison_rows({"nominal": summary})
    assert not JOINT_ROWS & {label for label, _ in rows}
    report = (out / "report.html").read_text()
    for text in ("limiting-joint", "limiting-pair", "leg diameter", "clearance margin"):
        assert text not in report, text
    page = (out / "animation.html").read_text()
    data = _page_data(page)
    assert "cylinders" not in data and data["traces"] == TRACES
    assert len(data["figure"]["data"]) == len(TRACES)
    assert list(data["methods"]["nominal"]) == [
        "duration", "t", "u", "pts", "legs", "margins", "trace", "colour",
    ]  # fmt: skip
    assert f"<script>{PAGE_SCRIPT}</script>" in page and "cylinder" not in page
    only_joints = ho.load_problem(
        _copy(tmp_path / "j", joints="{max_angle_deg: 40}", diameter=None)
    )
    assert path_columns(only_joints) == [*PATH_COLUMNS, "max_joint_angle_deg"]
    only_legs = ho.load_problem(_copy(tmp_path / "d", joints=None, diameter=DIAMETER))
    assert path_columns(only_legs) == [*PATH_COLUMNS, "min_clearance"]


def test_task_summary_takes_the_worst_segment(tmp_path):
    """A task's figures: the largest angle and the smallest clearance of its segments, with
    the segment they are in; its path CSV has the columns on every segment's rows."""
    from hybrid_opt.problem import load_task
    from hybrid_opt.runs import run_task

    file = _copy(
        tmp_path, joints="{max_angle_deg: 40}", diameter=DIAMETER, problem="task_square.yaml"
    )
    out = tmp_path / "out"
    run_task(load_task(file), ["nominal"], timing=False, out=out, plots=False)
    s = json.loads((out / "summary.json").read_text())["results"]["nominal"]
    parts = s["segments"]
    assert len(parts) == 2 and all("max_joint_angle_deg" in p for p in parts)
    top = int(np.argmax([p["max_joint_angle_deg"] for p in parts]))
    assert s["max_joint_angle_deg"] == parts[top]["max_joint_angle_deg"]
    assert s["max_joint_angle_at"] == {**parts[top]["max_joint_angle_at"], "segment": top}
    assert s["min_clearance"] == min(p["min_clearance"] for p in parts)
    assert s["limiting_pair"]["segment"] in (0, 1)
    lb = s["certificate"]["min_lower_bound"]
    seg_lbs = [p["certificate"]["min_lower_bound"] for p in parts]
    assert lb["clearance"] == min(b["clearance"] for b in seg_lbs)
    assert lb["joint_angle"] == min(b["joint_angle"] for b in seg_lbs)
    csv = read_path_csv(out / "nominal_path.csv")
    assert list(csv)[-2:] == ["max_joint_angle_deg", "min_clearance"]
    assert np.max(csv["max_joint_angle_deg"]) <= s["max_joint_angle_deg"] + 1e-9
    assert np.min(csv["min_clearance"]) >= s["min_clearance"] - 1e-9


def test_script_tags_of_several_conditions():
    src = "a\n /*cyl*/ b\n /*force,cyl*/ c\n /*force*/ d\n /*plain*/ e\nf"
    assert script_variant(src, False) == "a\n e\nf"
    assert script_variant(src, True) == "a\n d\nf"
    assert script_variant(src, False, cylinders=True) == "a\n b\n e\nf"
    assert script_variant(src, True, cylinders=True) == "a\n b\n c\n d\nf"
    assert script_variant(PAGE_SOURCE, False) == PAGE_SCRIPT
