"""The load's input side: robot ``actuators.f_max`` and ``bodies``, problem ``payload``,
``gravity`` and ``margins.force`` (docs/model.md, "Loads, actuator forces ..."): every
mistake a one-line ProblemFileError naming the file and the dotted field; the validated
values on Robot and Problem; ``Problem.load`` and ``Problem.force_limits``."""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

import hybrid_opt as ho
from conftest import FIELD_VALUES, PROBLEMS
from hybrid_opt.cli import main
from hybrid_opt.kinematics import Body, Load

ROBOT = yaml.safe_load((PROBLEMS / "robots" / "default.yaml").read_text())
FULL_ROBOT = {
    **copy.deepcopy(ROBOT),
    "actuators": {"v_max": 30, "a_max": 100, "f_max": 600},
    "bodies": {
        "platform_a": {"mass": 4.0, "com": [0, 0, 15], "inertia": [9000, 9000, 16000]},
        "platform_e": {"mass": 1.5, "com": [0, 0, 5]},
    },
}
PAYLOAD = {
    "mass": 20,
    "com": [30, 0, 80],
    "inertia": [2.0e5, 2.0e5, 1.0e5],
    "wrench": [0, 0, -50, 0, 0, 0],
}
BASE = {
    "robot": FULL_ROBOT,
    "start": [10, 10, 10, 0, 0, 0],
    "goal": [100, 80, 110, 0.15, 0.25, 0],
    "payload": PAYLOAD,
    "gravity": [0, 0, -9810],
    "margins": {"force": 0.1},
}
NON_SYMMETRIC = [[1000, 10, 0], [0, 1000, 0], [0, 0, 1000]]


def _with(path: str, value, base=BASE):
    data = copy.deepcopy(base)
    node = data
    keys = path.split(".")
    for k in keys[:-1]:
        node = node.setdefault(k, {})
    node[keys[-1]] = value
    return data


def _without(path: str, base=BASE):
    data = copy.deepcopy(base)
    node = data
    keys = path.split(".")
    for k in keys[:-1]:
        node = node[k]
    del node[keys[-1]]
    return data


def _write(tmp_path, data, name="p.yaml"):
    f = tmp_path / name
    f.write_text(yaml.safe_dump(data))
    return f


BAD = [
    # (change, field named, words in the message)
    (_with("robot.actuators.f_max", 0), "robot.actuators.f_max", "must be > 0"),
    (_with("robot.actuators.f_max", [600] * 8), "robot.actuators.f_max", "must have 9 values"),
    (_with("robot.actuators.f_max", float("inf")), "robot.actuators.f_max", "finite"),
    (_with("robot.actuators.f_max", "strong"), "robot.actuators.f_max", "must be a number"),
    (_with("robot.bodies.platform_a.mass", -1.0), "robot.bodies.platform_a.mass", ">= 0"),
    (_with("robot.bodies.platform_a.mass", float("nan")), "robot.bodies.platform_a.mass", "finite"),
    (_with("robot.bodies.platform_a.com", [0, 0]), "robot.bodies.platform_a.com", "3 values"),
    (
        _with("robot.bodies.platform_a.com", [0, 0, float("inf")]),
        "robot.bodies.platform_a.com",
        "finite",
    ),
    (
        _with("robot.bodies.platform_a.inertia", NON_SYMMETRIC),
        "robot.bodies.platform_a.inertia",
        "must be symmetric",
    ),
    (
        _with("robot.bodies.platform_e.inertia", [1000, 1000, 0]),
        "robot.bodies.platform_e.inertia",
        "not positive definite",
    ),
    (
        _with("robot.bodies.platform_e", {"mass": 0, "inertia": [1000, -1, 1000]}),
        "robot.bodies.platform_e.inertia",
        "not positive semi-definite",
    ),
    (
        _with("robot.bodies.platform_a.inertia", [[1, 0], [0, 1]]),
        "robot.bodies.platform_a.inertia",
        "3 values (principal moments) or a 3x3 matrix",
    ),
    (
        _with("robot.bodies.platform_a.inertia", [[1, 0, 0], [0, 1, 0], [0, 0]]),
        "robot.bodies.platform_a.inertia",
        "row 2 must have 3 values",
    ),
    (
        _with("robot.bodies.platform_a.inertia", [9000, float("nan"), 9000]),
        "robot.bodies.platform_a.inertia",
        "finite",
    ),
    (_with("robot.bodies.platform_b", {"mass": 1}), "robot.bodies.platform_b", "unknown field"),
    (_with("robot.bodies.platform_a.colour", 1), "robot.bodies.platform_a.colour", "unknown"),
    (_without("robot.bodies.platform_a.mass"), "robot.bodies.platform_a.mass", "missing"),
    (_with("robot.bodies", [1, 2]), "robot.bodies", "mapping"),
    (_with("payload.mass", -20), "payload.mass", "must be >= 0"),
    (_with("payload.mass", float("inf")), "payload.mass", "finite"),
    (_without("payload.mass"), "payload.mass", "missing"),
    (_with("payload.com", [30, 0, 80, 1]), "payload.com", "3 values"),
    (_with("payload.inertia", NON_SYMMETRIC), "payload.inertia", "must be symmetric"),
    (_with("payload.inertia", [2e5, 2e5, 0]), "payload.inertia", "not positive definite"),
    (_with("payload.inertia", [2e5, 2e5, -1e5]), "payload.inertia", "not positive definite"),
    (_with("payload.wrench", [0] * 5), "payload.wrench", "must have 6 values"),
    (_with("payload.wrench", [0, 0, float("nan"), 0, 0, 0]), "payload.wrench", "finite"),
    (_with("payload.force", [0, 0, -50]), "payload.force", "unknown field"),
    (_with("gravity", [0, -9810]), "gravity", "must have 3 values"),
    (_with("gravity", [0, 0, float("-inf")]), "gravity", "finite"),
    (_with("gravity", "down"), "gravity", "list of 3 numbers"),
    (_with("margins.force", 1.0), "margins.force", "[0, 1)"),
    (_with("margins.force", -0.1), "margins.force", "[0, 1)"),
    (_with("margins.force", float("nan")), "margins.force", "finite"),
    (_with("margins.force", "0.1"), "margins.force", "must be a number"),
    (_with("margins.forces", 0.1), "margins.forces", "did you mean 'force'?"),
]


@pytest.mark.parametrize("data,field,words", BAD, ids=[b[1] + ":" + b[2] for b in BAD])
def test_bad_load_input_names_file_and_field(tmp_path, data, field, words):
    f = _write(tmp_path, data)
    with pytest.raises(ho.ProblemFileError) as info:
        ho.load_problem(f)
    assert info.value.field == field
    assert words in info.value.message
    text = str(info.value)
    assert text.startswith(f"{f}: {field}: ") and "\n" not in text


@pytest.mark.parametrize(
    "path,value,words",
    [
        ("actuators.f_max", -5, "must be > 0"),
        ("bodies.platform_a.mass", -4, "must be >= 0"),
        ("bodies.platform_a.inertia", NON_SYMMETRIC, "must be symmetric"),
        ("bodies.platform_a.inertia", [9000, 0, 16000], "not positive definite"),
    ],
)
def test_a_robot_files_mistake_names_the_robot_file(tmp_path, capsys, path, value, words):
    robot = _with(path, value, FULL_ROBOT)
    _write(tmp_path, robot, "bot.yaml")
    f = _write(tmp_path, {**BASE, "robot": "bot.yaml"})
    with pytest.raises(ho.ProblemFileError) as info:
        ho.load_problem(f)
    assert info.value.field == path and words in info.value.message
    assert str(info.value).startswith(f"{tmp_path / 'bot.yaml'}: {path}: ")
    assert main(["check", str(f)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "bot.yaml" in err and path in err


def test_full_load_is_validated_and_normalised(tmp_path):
    p = ho.load_problem(_write(tmp_path, BASE))
    robot = p.robot
    np.testing.assert_array_equal(robot.f_max, 600.0)
    assert [(b.frame, b.mass) for b in robot.bodies] == [("A", 4.0), ("E", 1.5)]
    np.testing.assert_array_equal(robot.bodies[1].inertia, 0.0)  # a point mass
    assert isinstance(p.payload, Body) and p.payload.frame == "E" and p.payload.mass == 20.0
    np.testing.assert_array_equal(p.payload.com, [30, 0, 80])
    np.testing.assert_array_equal(p.payload.inertia, np.diag([2e5, 2e5, 1e5]))
    np.testing.assert_array_equal(p.wrench, [0, 0, -50, 0, 0, 0])
    np.testing.assert_array_equal(p.gravity, [0, 0, -9810])
    assert p.margins.force == 0.1
    np.testing.assert_allclose(p.force_limits, 0.9 * 600.0, rtol=1e-15)
    for arr in (robot.f_max, p.wrench, p.gravity, p.force_limits, p.payload.com):
        assert not arr.flags.writeable
    load = p.load
    assert isinstance(load, Load) and p.load is load  # built once
    assert load.bodies == (*robot.bodies, p.payload)
    np.testing.assert_array_equal(load.gravity, p.gravity)
    np.testing.assert_array_equal(load.wrench, p.wrench)


def test_inertia_forms_and_per_leg_force_limits():
    matrix = [[2e5, 1e3, -2e3], [1e3, 2e5, 0], [-2e3, 0, 1e5]]
    data = _with("payload.inertia", matrix)
    data = _with("robot.actuators.f_max", [600] * 6 + [300] * 3, data)
    data = _with("robot.bodies.platform_a.inertia", [0, 0, 0], data)  # zeros: a point mass
    data = _with("gravity", [0, 0, -1620], data)  # the Moon
    p = ho.problem.problem_from_dict(data)
    np.testing.assert_array_equal(p.payload.inertia, matrix)
    np.testing.assert_array_equal(p.robot.bodies[0].inertia, 0.0)
    np.testing.assert_array_equal(p.force_limits, [540] * 6 + [270] * 3)
    np.testing.assert_array_equal(p.load.gravity, [0, 0, -1620])
    massless = ho.problem.problem_from_dict(_with("payload", {"mass": 0, "wrench": [1] * 6}))
    assert massless.payload.mass == 0.0 and massless.wrench.tolist() == [1.0] * 6


WITHOUT_LOAD = sorted(p.name for p in PROBLEMS.glob("*.yaml") if "payload:" not in p.read_text())


def test_the_suite_has_problems_with_and_without_loads():
    assert len(WITHOUT_LOAD) >= 8 and {"payload.yaml", "force_infeasible.yaml"}.isdisjoint(
        WITHOUT_LOAD
    )


@pytest.mark.parametrize("name", WITHOUT_LOAD)
def test_problems_without_load_data_are_as_before(name):
    """No f_max, bodies, payload or gravity in a file: nothing new to check."""
    if name == "task_square.yaml":
        problem = ho.problem.load_task(PROBLEMS / name).segments[0]
    else:
        problem = ho.load_problem(PROBLEMS / name)
    assert problem.robot.f_max is None and problem.robot.bodies == ()
    assert problem.payload is None and problem.force_limits is None
    assert problem.margins.force == 0.0
    np.testing.assert_array_equal(problem.gravity, [0, 0, -9810])
    np.testing.assert_array_equal(problem.wrench, 0.0)
    assert problem.load.bodies == () and not np.any(problem.load.wrench)
    assert problem.spec.payload is None


def test_replace_keeps_and_merges_the_load(tmp_path):
    p = ho.load_problem(_write(tmp_path, BASE))
    same = p.replace(samples=11)
    assert same.payload.mass == p.payload.mass
    np.testing.assert_array_equal(same.payload.com, p.payload.com)
    np.testing.assert_array_equal(same.wrench, p.wrench)
    assert same.load is not p.load and same.load.bodies[-1].mass == 20.0
    lighter = p.replace(payload={"mass": 5.0})  # merged: com, inertia and wrench kept
    assert lighter.payload.mass == 5.0
    np.testing.assert_array_equal(lighter.payload.com, [30, 0, 80])
    np.testing.assert_array_equal(lighter.payload.inertia, p.payload.inertia)
    np.testing.assert_array_equal(lighter.wrench, p.wrench)
    pushed = p.replace(payload={"wrench": [5, 0, 0, 0, 0, 0]})
    assert pushed.payload.mass == 20.0 and pushed.wrench.tolist() == [5, 0, 0, 0, 0, 0]
    assert p.replace(wrench=[0, 0, 0, 0, 0, 9]).wrench[5] == 9.0
    bare = p.replace(payload=None)
    assert bare.payload is None and not np.any(bare.wrench)
    assert bare.load.bodies == p.robot.bodies
    tool_only = p.replace(payload=None, wrench=[0, 0, -5, 0, 0, 0])
    assert tool_only.payload is None and tool_only.load.wrench[2] == -5.0
    again = tool_only.replace(samples=21)  # a wrench without a payload survives a copy
    assert again.payload is None and again.wrench[2] == -5.0
    looser = p.replace(margins={"force": 0.5})
    assert looser.margins.det_hex_ratio == p.margins.det_hex_ratio
    np.testing.assert_array_equal(looser.force_limits, 300.0)
    moon = p.replace(gravity=np.array([0, 0, -1620.0]))
    assert moon.load.gravity[2] == -1620.0
    new = p.replace(payload=Body("E", 2.0, [0, 0, 10]))
    assert new.payload.mass == 2.0 and new.wrench[2] == -50.0
    for changes, field, words in (
        ({"payload": {"mass": -1}}, "payload.mass", ">= 0"),
        ({"payload": {"inertia": NON_SYMMETRIC}}, "payload.inertia", "symmetric"),
        ({"payload": {"mass": 1, "colour": 1}}, "payload.colour", "unknown field"),
        ({"payload": Body("A", 1.0)}, "payload", "frame 'E'"),
        ({"payload": "heavy"}, "payload", "must be a Body"),
        ({"payload": {"wrench": [0] * 6}, "wrench": [0] * 6}, "payload.wrench", "given twice"),
        ({"wrench": [0, 0, 1]}, "payload.wrench", "must have 6 values"),
        ({"gravity": [0, 0]}, "gravity", "must have 3 values"),
        ({"gravity": [0, 0, np.nan]}, "gravity", "finite"),
        ({"margins": {"force": 1.5}}, "margins.force", "[0, 1)"),
    ):
        with pytest.raises(ho.ProblemFileError) as info:
            p.replace(**changes)
        assert info.value.field == field and words in info.value.message, str(info.value)


def test_hand_built_problem_takes_every_field_back(tmp_path):
    p = ho.load_problem(_write(tmp_path, BASE))
    fields = {f.name: getattr(p, f.name) for f in dataclasses.fields(p) if f.init}
    copy_ = ho.Problem(**fields)
    assert copy_.payload.mass == 20.0 and copy_.wrench[2] == -50.0
    as_mapping = ho.Problem(**{**fields, "payload": PAYLOAD, "wrench": np.zeros(6)})
    np.testing.assert_array_equal(as_mapping.wrench, p.wrench)
    np.testing.assert_array_equal(as_mapping.payload.inertia, p.payload.inertia)


def test_tasks_carry_the_load_to_every_segment():
    data = {k: v for k, v in BASE.items() if k not in ("start", "goal")}
    data["waypoints"] = [[0, 0, 0, 0, 0, 0], [20, 0, 0, 0, 0, 0], [20, 20, 0, 0, 0, 0]]
    task = ho.problem.task_from_dict(data)
    assert len(task.segments) == 2
    for seg in task.segments:
        assert seg.payload.mass == 20.0 and seg.wrench[2] == -50.0
        np.testing.assert_array_equal(seg.force_limits, 540.0)


_values = FIELD_VALUES
_paths = [
    "payload",
    "payload.mass",
    "payload.com",
    "payload.inertia",
    "payload.wrench",
    "gravity",
    "margins.force",
    "robot.actuators.f_max",
    "robot.bodies",
    "robot.bodies.platform_a",
    "robot.bodies.platform_a.mass",
    "robot.bodies.platform_e.inertia",
]


@settings(max_examples=150, deadline=None, derandomize=True)
@given(st.sampled_from(_paths), _values)
def test_any_bad_load_value_is_a_file_error_never_a_crash(path, value):
    try:
        problem = ho.problem.problem_from_dict(_with(path, value), "fuzz.yaml")
    except ho.ProblemFileError as exc:
        assert str(exc).startswith("fuzz.yaml: ") and "\n" not in str(exc)
    else:
        assert isinstance(problem.load, Load)


@settings(max_examples=80, deadline=None, derandomize=True)
@given(
    st.lists(st.floats(-2e4, 1e6), min_size=3, max_size=3),
    st.lists(st.floats(-3.2, 3.2), min_size=3, max_size=3),
    st.sampled_from([0.0, 0.5, 20.0]),
    st.booleans(),
)
def test_an_inertia_is_accepted_when_symmetric_and_definite(moments, angles, mass, skew):
    """``R diag(moments) R^T``: accepted when every principal moment is clearly positive
    (or, massless, none clearly negative) and when all are zero (a point mass); refused,
    naming payload.inertia, when one is negative (or, with a mass, zero and others not) or
    the matrix is not symmetric."""
    rot = np.eye(3)
    for axis, t in enumerate(angles):
        c, s_ = np.cos(t), np.sin(t)
        j, k = [(1, 2), (0, 2), (0, 1)][axis]
        step = np.eye(3)
        step[j, j] = step[k, k] = c
        step[j, k], step[k, j] = -s_, s_
        rot = rot @ step
    inertia = rot @ np.diag(moments) @ rot.T
    inertia = 0.5 * (inertia + inertia.T)  # exactly symmetric
    if skew:
        inertia[0, 1] += 1e-3 * np.abs(inertia).max() + 1.0
    low, high = min(moments), max(np.abs(moments))
    try:
        ho.problem.problem_from_dict(
            _with("payload", {"mass": mass, "inertia": inertia.tolist()}), "f.yaml"
        )
    except ho.ProblemFileError as exc:
        assert exc.field == "payload.inertia" and str(exc).startswith("f.yaml: payload.inertia: ")
        # clearly acceptable: well inside the library's tolerance (1e-9 of the largest
        # moment), whatever the rounding of the rotation (~1e-16 of it)
        clear = low > 1e-6 * high if mass > 0 else low > -1e-12 * high
        clear = clear or not np.any(moments)
        assert skew or not clear, (moments, mass, exc.message)
        if skew:
            assert "must be symmetric" in exc.message
    else:
        assert not skew
        point_mass = not np.any(moments)
        assert point_mass or (low > 0 if mass > 0 else low >= -1e-6 * high)
