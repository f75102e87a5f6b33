"""Problem and robot files: strict validation, one-line messages naming file and field."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

import hybrid_opt as ho
from conftest import FIELD_VALUES, PROBLEMS
from hybrid_opt.cli import main

ROBOT = yaml.safe_load((PROBLEMS / "robots" / "default.yaml").read_text())
BASE = {"robot": ROBOT, "start": [10, 10, 10, 0, 0, 0], "goal": [100, 80, 110, 0.15, 0.25, 0]}


def _write(tmp_path, data, name="p.yaml"):
    f = tmp_path / name
    f.write_text(yaml.safe_dump(data) if not isinstance(data, str) else data)
    return f


def _with(path: str, value):
    data = copy.deepcopy(BASE)
    node = data
    keys = path.split(".")
    for k in keys[:-1]:
        node = node.setdefault(k, {})
    node[keys[-1]] = value
    return data


BAD = [
    # (change, expected field in the message, expected words)
    (_with("colour", "red"), "colour", "unknown field"),
    (_with("margins.det_hex", 0.1), "margins.det_hex", "unknown field"),
    (_with("robot.hexapod.spare", 1), "robot.hexapod.spare", "unknown field"),
    (_with("start", [1, 2, 3]), "start", "must have 6 values"),
    (
        _with("robot.hexapod.base_joints", {"radius": 150, "angles_deg": [0, 60, 120]}),
        "robot.hexapod.base_joints.angles_deg",
        "6 angles",
    ),
    (
        _with("robot.tripod.lower_joints", [[0, 0, 0], [1, 0, 0]]),
        "robot.tripod.lower_joints",
        "3 rows",
    ),
    (_with("robot.legs.min", [200] * 8), "robot.legs.min", "must have 9 values"),
    (_with("goal", [100, 80, float("inf"), 0, 0, 0]), "goal", "finite"),
    (_with("margins.det_hex_ratio", float("nan")), "margins.det_hex_ratio", "finite"),
    (_with("robot.legs", {"min": 300, "max": 250}), "robot.legs.max", "min >= max"),
    (_with("delta_bounds", [0.8, 0.2]), "delta_bounds", "min >= max"),
    (
        _with("robot.hexapod.platform_joints", {"radius": 0, "angles_deg": [0] * 6}),
        "robot.hexapod.platform_joints.radius",
        "must be > 0",
    ),
    (
        _with("robot.tripod.upper_joints", {"radius": -60, "angles_deg": [90, 210, 330]}),
        "robot.tripod.upper_joints.radius",
        "must be > 0",
    ),
    (_with("samples", "many"), "samples", "integer"),
    (_with("objective", "fastest"), "objective", "smooth"),
    (_with("robot.actuators.v_max", 0), "robot.actuators.v_max", "> 0"),
    (_with("delta", 1.5), "delta", "outside delta_bounds"),
    ({k: v for k, v in BASE.items() if k != "goal"}, "goal", "missing"),
]


@pytest.mark.parametrize("data,field,words", BAD, ids=[b[1] + ":" + b[2] for b in BAD])
def test_bad_input_exit_2_names_field(tmp_path, capsys, data, field, words):
    f = _write(tmp_path, data)
    with pytest.raises(ho.ProblemFileError) as info:
        ho.load_problem(f)
    assert info.value.field == field
    assert words in info.value.message
    for command in (["check", str(f)], ["solve", str(f), "--out", str(tmp_path / "out")]):
        assert main(command) == 2
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0, err
        assert str(f) in err and field in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()  # nothing half-written


def test_bad_robot_file_is_named(tmp_path):
    robot = copy.deepcopy(ROBOT)
    robot["legs"]["max"] = "long"
    rf = _write(tmp_path, robot, "bot.yaml")
    f = _write(tmp_path, {**BASE, "robot": "bot.yaml"})
    with pytest.raises(ho.ProblemFileError, match=r"bot\.yaml: legs\.max: must be a number"):
        ho.load_problem(f)
    assert rf.exists()


@pytest.mark.parametrize(
    "text,words",
    [
        ("start: [1, 2\n", "not valid YAML"),
        ("- 1\n- 2\n", "must be a YAML mapping"),
        ("!!python/object:os.system {}\n", "unsupported YAML tag !!python/object"),
    ],
)
def test_not_yaml(tmp_path, text, words):
    f = _write(tmp_path, text)
    with pytest.raises(ho.ProblemFileError, match=words):
        ho.load_problem(f)


def test_missing_files(tmp_path, capsys):
    assert main(["check", str(tmp_path / "nope.yaml")]) == 2
    assert "cannot read file" in capsys.readouterr().err
    f = _write(tmp_path, {**BASE, "robot": "missing.yaml"})
    with pytest.raises(ho.ProblemFileError, match=r"robot: robot file 'missing\.yaml' not found"):
        ho.load_problem(f)


def test_both_joint_forms_and_per_leg_limits(tmp_path):
    ang_b = np.deg2rad([-10, 10, 110, 130, 230, 250])
    rows = [[150 * np.cos(a), 150 * np.sin(a), 0.0] for a in ang_b]
    robot = copy.deepcopy(ROBOT)
    robot["hexapod"]["base_joints"] = rows
    robot["legs"] = {"min": [226.11] * 9, "max": [326.11] * 6 + [330.0] * 3}
    robot["actuators"] = {"v_max": [30] * 6 + [20] * 3, "a_max": 100}
    p = ho.problem.problem_from_dict(
        {**BASE, "robot": robot, "timing": {"rate_hz": 50, "v_max": 10}}
    )
    ref = ho.load_robot(PROBLEMS / "robots" / "default.yaml")
    np.testing.assert_allclose(p.robot.geometry.base_joints, ref.geometry.base_joints, atol=1e-12)
    assert p.robot.leg_max[8] == 330.0 and p.robot.v_max[7] == 20
    np.testing.assert_array_equal(p.v_max, 10.0)  # the problem's timing overrides the robot
    np.testing.assert_array_equal(p.a_max, 100.0)
    assert p.timing.rate_hz == 50


def test_defaults_of_model_md(paper):
    assert paper.samples == 101 and paper.delta_bounds == (0.0, 1.0)
    np.testing.assert_array_equal(paper.delta, 0.5)
    assert (paper.margins.det_hex_ratio, paper.margins.det_tri_ratio, paper.margins.stroke) == (
        0.1,
        0.1,
        0.0,
    )
    assert paper.detour.max_offset == 20 and paper.objective == "smooth"


_values = FIELD_VALUES
_fields = [
    "start",
    "goal",
    "samples",
    "delta",
    "delta_bounds",
    "margins",
    "detour",
    "timing",
    "objective",
    "optimal",
    "robot",
    "name",
]


@settings(max_examples=150, deadline=None, derandomize=True)
@given(st.sampled_from(_fields), _values)
def test_any_bad_value_is_a_file_error_never_a_crash(field, value):
    """Whatever a field holds, loading either succeeds or raises ProblemFileError (exit 2)."""
    data = copy.deepcopy(BASE)
    data[field] = value
    try:
        problem = ho.problem.problem_from_dict(data, "fuzz.yaml", base_dir=PROBLEMS)
    except ho.ProblemFileError as exc:
        assert str(exc).startswith("fuzz.yaml: ") and "\n" not in str(exc)
    else:
        assert problem.samples >= 3


_robot_paths = [
    "hexapod.base_joints",
    "hexapod.platform_joints",
    "hexapod.home_height",
    "tripod.lower_joints",
    "tripod.upper_joints",
    "tripod.home_height",
    "tool_offset",
    "legs",
    "legs.min",
    "legs.max",
    "actuators",
    "actuators.v_max",
    "name",
    "hexapod.base_joints.radius",
    "hexapod.base_joints.angles_deg",
]


@settings(max_examples=150, deadline=None, derandomize=True)
@given(st.sampled_from(_robot_paths), _values)
def test_any_bad_robot_value_is_a_file_error_never_a_crash(path, value):
    robot = _with(f"robot.{path}", value)["robot"]
    try:
        ho.problem.robot_from_dict(robot, "bot.yaml")
    except ho.ProblemFileError as exc:
        assert str(exc).startswith("bot.yaml: ") and "\n" not in str(exc)


def test_singular_home_geometry_is_rejected(tmp_path):
    robot = copy.deepcopy(ROBOT)
    robot["hexapod"]["platform_joints"] = {"radius": 130, "angles_deg": [0, 0, 120, 120, 240, 240]}
    robot["hexapod"]["base_joints"] = {"radius": 130, "angles_deg": [0, 0, 120, 120, 240, 240]}
    with pytest.raises(ho.ProblemFileError, match=r"bot\.yaml: hexapod: the hexapod is singular"):
        ho.problem.robot_from_dict(robot, "bot.yaml")


def test_typo_suggests_the_key_before_the_missing_field(tmp_path):
    data = _with("robot.hexapod.home_hieght", 224)
    del data["robot"]["hexapod"]["home_height"]
    with pytest.raises(ho.ProblemFileError) as info:
        ho.load_problem(_write(tmp_path, data))
    assert info.value.field == "robot.hexapod.home_hieght"
    assert info.value.message == "unknown field 'home_hieght' (did you mean 'home_height'?)"


def test_replace_validates_and_merges_sections(paper):
    tight = paper.replace(detour={"max_offset": 0.5}, samples=11)
    assert tight.detour.max_offset == 0.5 and tight.detour.step == paper.detour.step
    assert tight.samples == 11 and tight.robot is paper.robot and tight.name == paper.name
    with pytest.raises(ho.ProblemFileError) as info:
        paper.replace(detour={"max_offset": -1.0})
    assert info.value.field == "detour.max_offset" and "must be >= 0" in info.value.message
    with pytest.raises(ho.ProblemFileError, match=r"delta: 1\.5 is outside delta_bounds"):
        paper.replace(delta=1.5)
    with pytest.raises(ho.ProblemFileError, match="unknown field 'seeds'"):
        paper.replace(optimal={"seeds": "greedy"})
