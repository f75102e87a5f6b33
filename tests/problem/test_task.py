"""Tasks: waypoints planned, certified and timed as one motion."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import yaml

import hybrid_opt as ho
from conftest import PROBLEMS
from hybrid_opt.cli import main
from hybrid_opt.outputs._files import read_path_csv
from hybrid_opt.paths._waypoints import NominalPath
from hybrid_opt.problem._task import load_task, task_from_dict
from hybrid_opt.runs._task_run import run_task

ROBOT = str(PROBLEMS / "robots" / "default.yaml")
SQUARE = yaml.safe_load((PROBLEMS / "task_square.yaml").read_text())
SQUARE["robot"] = ROBOT
POSE = ("x", "y", "z", "alpha", "beta", "gamma")


@pytest.fixture(scope="module")
def square_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("square")
    task = task_from_dict(SQUARE, "square.yaml")
    return task, run_task(task, ["greedy", "optimal"], out=out), out


def test_two_waypoints_are_the_problem_from_start_to_goal(paper):
    data = yaml.safe_load((PROBLEMS / "paper.yaml").read_text())
    data["robot"] = ROBOT
    start, goal = data.pop("start"), data.pop("goal")
    task = task_from_dict({**data, "waypoints": [start, goal]})
    (seg,) = task.segments
    assert task.is_single and seg.via == ()
    for planner in (ho.plan_greedy, ho.plan_optimal):
        a, b = planner(seg), planner(paper)
        np.testing.assert_array_equal(a.path.poses, b.path.poses)
        np.testing.assert_array_equal(a.path.deltas, b.path.deltas)


def test_nominal_path_through_waypoints_is_smooth_and_does_not_overshoot():
    poses = np.array([SQUARE["waypoints"][0]] + [e["pose"] for e in SQUARE["waypoints"][1:4]])
    path = NominalPath(poses)
    np.testing.assert_allclose(path.poses(path.knots), poses, atol=1e-12)
    for order in (1, 2):  # velocity and acceleration continuous at the waypoints
        for u in path.knots[1:-1]:
            left, right = path.poses([u - 1e-9], order), path.poses([u + 1e-9], order)
            assert np.max(np.abs(left - right)) < 1e-4 * (1 + np.max(np.abs(left))), order
    # acceleration and jerk are zero at every waypoint (both pieces' ends), velocity is not
    np.testing.assert_allclose(path.poses(path.knots, 2), 0.0, atol=1e-9)
    np.testing.assert_allclose(path.poses(path.knots[1:-1], 3), 0.0, atol=1e-6)
    assert np.max(np.abs(path.poses(path.knots[1:-1], 1))) > 1.0
    np.testing.assert_allclose(path.poses([0.0, 1.0], 1), 0.0, atol=1e-9)  # rest at the stops
    u = np.linspace(0, 1, 3001)
    p = path.poses(u)
    for j in range(path.m):  # each coordinate within the range of its piece's two waypoints
        part = p[(u >= path.knots[j]) & (u <= path.knots[j + 1])]
        lo = np.minimum(poses[j], poses[j + 1]) - 1e-9
        hi = np.maximum(poses[j], poses[j + 1]) + 1e-9
        assert np.all(part >= lo) and np.all(part <= hi), j


def test_the_profile_passes_through_every_waypoint_and_rests_at_stops(square_run):
    task, outcome, out = square_run
    assert outcome.certified("optimal") and outcome.certified("greedy")
    prof = read_path_csv(out / "optimal_profile.csv")
    path = read_path_csv(out / "optimal_path.csv")
    legs = np.column_stack([prof[f"l{i}"] for i in range(1, 10)])
    v = np.column_stack([prof[f"v{i}"] for i in range(1, 10)])
    robot = task.robot
    # the path CSV has a row exactly at every waypoint; the profile reaches the legs of each
    # stop, and passes each pass-through waypoint between two ticks (its rows are on the
    # control clock): within half a period at the largest speed
    period = 1 / task.segments[0].timing.rate_hz
    for i, w in enumerate(task.waypoints):
        rows = np.flatnonzero(np.all(np.abs(_poses(path) - np.asarray(w.pose)) < 1e-9, axis=1))
        assert len(rows), f"no path row at waypoint {i}"
        r = rows[0]
        delta = np.array([path["delta_z"][r], path["delta_alpha"][r], path["delta_beta"][r]])
        target = robot.leg_lengths(np.asarray(w.pose), delta[None, :])[0]
        near = np.min(np.max(np.abs(legs - target), axis=1))
        assert near < (1e-6 if w.stop else np.max(np.abs(v)) * period / 2), i
    # at rest at each stop for its dwell, moving through the pass-through waypoints
    t, seg = prof["t"], prof["segment"]
    assert np.all(np.diff(t) >= -1e-12) and t[-1] == pytest.approx(
        outcome.summary("optimal")["duration_s"]
    )
    k = int(np.flatnonzero(seg == 1)[0])  # the first row of the segment after the dwell
    still = np.all(np.abs(v) < 1e-9, axis=1)
    dwell = t[k - 1] - t[np.flatnonzero(~still[:k])[-1] + 1]
    assert dwell >= 0.5 - 1e-9
    assert not still[(t > 0.05) & (seg == 0) & (t < t[k - 1] - 0.6)].any()


def test_velocity_is_continuous_through_pass_through_waypoints(square_run):
    _task, _outcome, out = square_run
    prof = read_path_csv(out / "optimal_profile.csv")
    v = np.column_stack([prof[f"v{i}"] for i in range(1, 10)])
    a = np.column_stack([prof[f"a{i}"] for i in range(1, 10)])
    dt = np.diff(prof["t"])[:-1]
    ok = dt > 1e-6
    jumps = np.abs(np.diff(v, axis=0))[:-1][ok]
    # between control periods a speed changes by at most a_max dt: no step at a waypoint
    assert np.all(jumps <= 100.0 * dt[ok, None] * (1 + 1e-6) + 1e-9)
    assert np.max(np.abs(a)) <= 100 * (1 + 1e-9)


def test_a_task_whose_middle_segment_is_infeasible_names_it(tmp_path, capsys):
    data = copy.deepcopy(SQUARE)
    data["waypoints"] = [
        [0, 0, 20, 0, 0, 0],
        [10, 0, 20, 0, 0, 0],
        [10, 0, -40, 0, 0, 0],  # 60 mm below: every leg too short, for every Delta
        [0, 0, 20, 0, 0, 0],
    ]
    f = tmp_path / "bad.yaml"
    f.write_text(yaml.safe_dump(data))
    rc = main(["solve", str(f), "--method", "optimal", "--out", str(tmp_path / "o"), "--no-plots"])
    assert rc == 3
    text = capsys.readouterr().out
    assert "optimal: infeasible: segment 1 (waypoints 1 -> 2): proven infeasible" in text


BAD = [
    ({"waypoints": [[0, 0, 20, 0, 0, 0], [1, 2, 3, 4, 5]]}, "waypoints[1].pose", "6 values"),
    ({"waypoints": [[0, 0, 20, 0, 0, 0], [0, 0, float("nan"), 0, 0, 0]]}, "waypoints[1].pose", ""),
    (
        {"waypoints": [[0, 0, 20, 0, 0, 0], {"pose": [5, 0, 20, 0, 0, 0], "dwell": -1}]},
        "waypoints[1].dwell",
        ">= 0",
    ),
    (
        {"waypoints": [[0, 0, 20, 0, 0, 0], [0, 0, 20, 0, 0, 0], [5, 0, 20, 0, 0, 0]]},
        "waypoints[1].pose",
        "equals the waypoint before it",
    ),
    ({"waypoints": [[0, 0, 20, 0, 0, 0]]}, "waypoints", "at least 2"),
    (
        {"waypoints": [[0, 0, 20, 0, 0, 0], [5, 0, 20, 0, 0, 0]], "start": [0] * 6},
        "start",
        "not both",
    ),
    (
        {"waypoints": [{"pose": [0, 0, 20, 0, 0, 0], "stop": False}, [5, 0, 20, 0, 0, 0]]},
        "waypoints[0].stop",
        "first and last stop",
    ),
    (
        {"waypoints": [[0, 0, 20, 0, 0, 0], {"pose": [5, 0, 20, 0, 0, 0], "speed": 3}]},
        "waypoints[1].speed",
        "unknown field",
    ),
]


@pytest.mark.parametrize("data,field,words", BAD, ids=[b[1] + ":" + b[2] for b in BAD])
def test_bad_waypoints_are_one_line_errors(tmp_path, capsys, data, field, words):
    f = tmp_path / "t.yaml"
    f.write_text(yaml.safe_dump({"robot": ROBOT, **data}))
    with pytest.raises(ho.ProblemFileError) as info:
        load_task(f)
    assert info.value.field == field and words in info.value.message
    assert main(["solve", str(f), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and field in err
    assert not (tmp_path / "o").exists()


def test_waypoints_from_a_csv(tmp_path):
    (tmp_path / "w.csv").write_text(
        "x,y,z,alpha,beta,gamma,stop,dwell\n0,0,20,0,0,0,true,0\n"
        "40,0,25,0.05,0,0,false,0\n40,40,30,0.05,0.05,0,true,1.5\n"
    )
    task = task_from_dict(
        {"robot": ROBOT, "waypoints": {"csv": "w.csv"}}, "t.yaml", base_dir=tmp_path
    )
    assert len(task.segments) == 1 and len(task.segments[0].via) == 1
    assert task.dwells == (0.0, 1.5)


@pytest.mark.parametrize(
    ("rows", "field", "words"),
    [
        ("0,0,20,0,0,0\n40,0,2x5,0,0,0\n", "waypoints[1].pose", "w.csv line 3, column z: '2x5'"),
        ("0,0,20,0,0,0\n40,0,25,0\n", "waypoints[1]", "w.csv line 3: 4 values, the header has 6"),
        ("0,0,20,0,0,abc\n", "waypoints[0].pose", "w.csv line 2, column gamma: 'abc'"),
    ],
)
def test_a_bad_csv_waypoint_names_its_line_column_and_value(tmp_path, rows, field, words):
    """A bad row of a CSV waypoints file: the error names the file, its line (the header is
    line 1), the column and the value it could not read."""
    (tmp_path / "w.csv").write_text("x,y,z,alpha,beta,gamma\n" + rows)
    with pytest.raises(ho.ProblemFileError) as info:
        task_from_dict({"robot": ROBOT, "waypoints": {"csv": "w.csv"}}, "t.yaml", base_dir=tmp_path)
    assert info.value.field == field
    assert words in info.value.message, info.value.message


def test_a_bad_stop_or_dwell_in_a_csv_names_its_line_and_value(tmp_path):
    (tmp_path / "w.csv").write_text(
        "x,y,z,alpha,beta,gamma,stop,dwell\n0,0,20,0,0,0,true,0\n40,0,25,0,0,0,maybe,0\n"
    )
    with pytest.raises(ho.ProblemFileError) as info:
        task_from_dict({"robot": ROBOT, "waypoints": {"csv": "w.csv"}}, "t.yaml", base_dir=tmp_path)
    assert info.value.field == "waypoints[1].stop"
    assert "w.csv line 3, column stop: 'maybe' must be true or false" in info.value.message


def _poses(csv: dict) -> np.ndarray:
    return np.column_stack([csv[k] for k in POSE])


def test_a_jerk_limited_task_keeps_its_jerk_columns(tmp_path):
    """With timing.j_max the joined profile carries j1..j9 (held at zero in a dwell)."""
    data = copy.deepcopy(SQUARE)
    data["waypoints"] = [
        [0, 0, 20, 0, 0, 0],
        {"pose": [20, 0, 20, 0, 0, 0], "dwell": 0.3},
        [0, 0, 20, 0, 0, 0],
    ]
    data["timing"] = {"j_max": 2000}
    task = task_from_dict(data, "j.yaml")
    run_task(task, "nominal", out=tmp_path / "o", plots=False)
    prof = read_path_csv(tmp_path / "o" / "nominal_profile.csv")
    j = np.column_stack([prof[f"j{i}"] for i in range(1, 10)])
    assert np.max(np.abs(j)) <= 2000 * (1 + 1e-6) and np.max(np.abs(j)) > 100
    assert set(np.unique(prof["segment"])) == {0.0, 1.0}


STOPJUMP = {
    "name": "stopjump",
    "robot": ROBOT,
    "samples": 21,
    "waypoints": [
        [21.59, -15.81, 58.97, 0.0678, 0.0677, 0.0138],
        [6.57, -36.22, 49.52, -0.1498, -0.0077, 0.0217],
        [32.89, -12.76, 1.96, 0.0111, -0.1179, 0.1448],
    ],
}


def test_segments_keep_delta_at_their_shared_stop(tmp_path):
    """Found by review: each segment's optimal NLP chose its own Delta at a shared stop, and
    the joined profile stepped 20 mm in one period. A segment now starts with the Delta its
    predecessor ended with, and the profile's legs move within v_max through every stop."""
    task = task_from_dict(STOPJUMP, "stopjump.yaml")
    outcome = run_task(task, ["optimal", "optimal_fast"], out=tmp_path / "o", plots=False)
    for method in ("optimal", "optimal_fast"):
        assert outcome.certified(method), outcome.summary(method)["reason"]
        assert outcome.stop_jump(method) is None
        a = outcome.segments[0].runs[method].result.path.deltas[-1]
        b = outcome.segments[1].runs[method].result.path.deltas[0]
        np.testing.assert_array_equal(a, b)
        prof = read_path_csv(tmp_path / "o" / f"{method}_profile.csv")
        legs = np.column_stack([prof[f"l{i}"] for i in range(1, 10)])
        dt = np.diff(prof["t"])
        steps = np.abs(np.diff(legs, axis=0)).max(axis=1)
        assert np.all(steps <= 30.0 * dt * (1 + 1e-6) + 1e-9)


def test_a_task_whose_segments_disagree_at_a_stop_is_not_certified():
    """The safety net: segments planned apart (each free to pick its Delta at the stop)
    are joined by hand; if their legs differ at the stop, the task is not certified."""
    from hybrid_opt.runs._pipeline import run
    from hybrid_opt.runs._task_run import TaskRun

    task = task_from_dict(STOPJUMP, "stopjump.yaml")
    apart = tuple(run(seg, ["optimal"], timing=False) for seg in task.segments)
    outcome = TaskRun(task, apart, ("optimal",))
    jump = outcome.stop_jump("optimal")
    assert jump is not None and jump[1] > 1e-3
    s = outcome.summary("optimal")
    assert not s["certified"] and s["status"] == "not_certified"
    assert "the legs jump" in s["reason"] and "segment 0 (waypoints 0 -> 1)" in s["reason"]
