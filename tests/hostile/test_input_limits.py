"""Valid-looking problems, robots and tasks beyond what the tool can run: each refused at load
with one line naming the field (the command line: exit 2, nothing written), by the file and
by the API alike."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import yaml

import hybrid_opt as ho
from conftest import PROBLEMS
from hybrid_opt.cli import main
from hybrid_opt.problem import Task

ROBOT_FILE = PROBLEMS / "robots" / "default.yaml"
ROBOT = yaml.safe_load(ROBOT_FILE.read_text())
BASE = {"robot": str(ROBOT_FILE), "start": [0, 0, 0, 0, 0, 0], "goal": [5, 5, 5, 0, 0, 0]}
TASK = {
    "robot": str(ROBOT_FILE),
    "waypoints": [[0, 0, 0, 0, 0, 0], {"pose": [5, 5, 5, 0, 0, 0], "dwell": 1.0}],
}
ON_Z = [[0, 0, 10 * k] for k in range(6)]


def _robot(**changes) -> dict:
    data = yaml.safe_load(ROBOT_FILE.read_text())
    for part, joints in changes.items():
        section, name = part.split("__")
        data[section][name] = joints
    return data


CASES = {
    "dwell 1e300 s": ({**TASK, "timing": {"rate_hz": 1000}}, (1, 1e300), "waypoints[1].dwell"),
    "dwell 1e4 s at 1 kHz": ({**TASK, "timing": {"rate_hz": 1000}}, (1, 1e4), "waypoints[1].dwell"),
    "rate_hz 1e-300": ({**BASE, "timing": {"rate_hz": 1e-300}}, None, "timing.rate_hz"),
    "margins.stroke half the range": (
        {**BASE, "margins": {"stroke": 50.0}},
        None,
        "margins.stroke",
    ),
    "margins.stroke above": ({**BASE, "margins": {"stroke": 80.0}}, None, "margins.stroke"),
    "coincident tripod joints": (
        {**BASE, "robot": _robot(tripod__lower_joints={"radius": 80, "angles_deg": [90, 90, 330]})},
        None,
        "robot.tripod.lower_joints",
    ),
    "all joints on the z axis": (
        {
            **BASE,
            "robot": _robot(
                hexapod__base_joints=ON_Z,
                hexapod__platform_joints=ON_Z,
                tripod__lower_joints=ON_Z[:3],
                tripod__upper_joints=ON_Z[:3],
            ),
        },
        None,
        "robot.hexapod.base_joints",
    ),
}


def _data(case: str) -> dict:
    data, dwell, _ = CASES[case]
    data = yaml.safe_load(yaml.safe_dump(data))  # a deep copy
    if dwell is not None:
        data["waypoints"][dwell[0]]["dwell"] = dwell[1]
    return data


@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("command", ["check", "solve"])
def test_the_command_line_refuses_it_in_one_line(case, command, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    f = tmp_path / "p.yaml"
    f.write_text(yaml.safe_dump(_data(case)))
    out = tmp_path / "o"
    args = [command, str(f)] + (["--out", str(out)] if command == "solve" else [])
    assert main(args) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    err = captured.err.strip()
    assert "\n" not in err and CASES[case][2] in err, err
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["p.yaml"]


@pytest.mark.parametrize("case", list(CASES))
def test_the_api_refuses_it_naming_the_field(case):
    data = _data(case)
    with pytest.raises(ho.ProblemFileError) as info:
        if "waypoints" in data:
            ho.problem.task_from_dict(data)
        else:
            ho.problem.problem_from_dict(data)
    assert info.value.field == CASES[case][2], str(info.value)


def test_limits_hold_just_inside():
    task = ho.problem.task_from_dict(
        {
            **TASK,
            "waypoints": [TASK["waypoints"][0], {"pose": [5, 5, 5, 0, 0, 0], "dwell": 49.9}],
            "timing": {"rate_hz": 1000},
        }
    )
    assert task.dwells == (0.0, 49.9)
    paper = ho.load_problem(PROBLEMS / "paper.yaml")
    assert paper.replace(margins={"stroke": 49.99}).margins.stroke == 49.99
    assert paper.replace(timing={"rate_hz": 1.0}).timing.rate_hz == 1.0
    # a 3-3 hexapod (joints paired) is a real design: only the tripod's may not coincide
    paired = _robot(hexapod__base_joints={"radius": 150, "angles_deg": [0, 0, 120, 120, 240, 240]})
    assert ho.problem.robot_from_dict(paired).name == "default"


def test_a_hand_built_task_is_checked():
    task = ho.problem.task_from_dict({**TASK, "timing": {"rate_hz": 1000}})
    with pytest.raises(ho.ProblemFileError, match=r"waypoints\[1\]\.dwell: the dwells up to here"):
        dataclasses.replace(task, dwells=(0.0, 1e300))
    with pytest.raises(ho.ProblemFileError, match=r"dwells\[1\]: must be a finite number"):
        Task("t", task.segments, (0.0, float("inf")), ())
    with pytest.raises(ho.ProblemFileError, match=r"dwells: must be 2 numbers"):
        Task("t", task.segments, (0.0,), ())
    with pytest.raises(ho.ProblemFileError, match="segments"):
        Task("t", (), (0.0,), ())
    # 30,000 + 30,000 periods: each dwell alone fits, the two do not
    with pytest.raises(
        ho.ProblemFileError, match=r"dwells\[1\]: the dwells up to here hold 60,000"
    ):
        Task("t", task.segments, (30.0, 30.0), ())


def test_a_hand_built_robot_with_a_degenerate_layout_is_refused():
    robot = ho.load_robot(ROBOT_FILE)
    geo = dataclasses.replace(robot.geometry, lower_joints=np.zeros((3, 3)))
    with pytest.raises(ho.InputError, match=r"Robot\.geometry\.lower_joints: joints 1 and 2"):
        dataclasses.replace(robot, geometry=geo)
    on_z = np.array(ON_Z, dtype=float)
    geo = dataclasses.replace(robot.geometry, base_joints=on_z)
    with pytest.raises(ho.InputError, match=r"Robot\.geometry\.base_joints: .* one line"):
        dataclasses.replace(robot, geometry=geo)
