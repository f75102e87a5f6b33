"""The API's entry points check their arguments: a wrong type, a ragged list or an empty
request is an InputError of one line that names the argument, never an AttributeError deep
inside, a silent None or an empty summary."""

from __future__ import annotations

import numpy as np
import pytest

import hybrid_opt as ho

PAPER = ho.load_problem("problems/paper.yaml")
HOME = np.zeros((1, 6))

CASES = {
    "plan_optimal(text)": (lambda: ho.plan_optimal("text"), "problem"),
    "plan_greedy(None)": (lambda: ho.plan_greedy(None), "problem"),
    "plan_nominal(3)": (lambda: ho.plan_nominal(3), "problem"),
    "check_endpoints(dict)": (lambda: ho.check_endpoints({}), "problem"),
    "run(None)": (lambda: ho.run(None), "problem"),
    "certify_path(p, 'path')": (lambda: ho.certify_path(PAPER, "path"), "path"),
    "certify_path(None, path)": (lambda: ho.certify_path(None, ho.nominal_path(PAPER)), "problem"),
    "time_optimal_profile(p, None)": (lambda: ho.time_optimal_profile(PAPER, None), "path"),
    "timing_path(p, path)": (lambda: ho.timing_path(PAPER, ho.nominal_path(PAPER)), "result"),
    "check_poses ragged": (
        lambda: ho.check_poses(PAPER, [[0, 0, 0, 0, 0, 0], [1, 2, 3]], 0.5),
        "poses",
    ),
    "check_poses 5 columns": (lambda: ho.check_poses(PAPER, np.zeros((2, 5)), 0.5), "poses"),
    "check_poses delta=7": (lambda: ho.check_poses(PAPER, HOME, delta=7), "delta"),
    "check_poses delta='0.5'": (lambda: ho.check_poses(PAPER, HOME, delta="0.5"), "delta"),
    "robot ragged poses": (lambda: PAPER.robot.leg_lengths([[0, 0, 0], [0] * 6]), "poses"),
    "forward_kinematics(r, 'legs', 'guess')": (
        lambda: ho.forward_kinematics(PAPER.robot, "legs", "guess"),
        "legs",
    ),
    "forward_kinematics(None, ...)": (
        lambda: ho.forward_kinematics(None, np.zeros((1, 9)), HOME),
        "robot",
    ),
    "forward_kinematics ragged guess": (
        lambda: ho.forward_kinematics(PAPER.robot, PAPER.robot.home_legs, [[0] * 6, [0]]),
        "guess_poses",
    ),
    "forward_kinematics legs (1, 8)": (
        lambda: ho.forward_kinematics(PAPER.robot, np.zeros((1, 8)), HOME),
        "legs",
    ),
    "run(p, methods=[])": (lambda: ho.run(PAPER, methods=[]), "methods"),
}


@pytest.mark.parametrize("case", list(CASES))
def test_a_bad_argument_is_an_input_error_naming_it(case, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # run(..., methods=[]) must write nothing anywhere
    call, word = CASES[case]
    with pytest.raises(ho.InputError) as info:
        call()
    message = str(info.value)
    assert word in message.split()[0] or f"{word} " in message, message
    assert "\n" not in message
    assert not any(tmp_path.iterdir())


def test_a_per_pose_delta_outside_the_bounds_is_a_violation_not_an_error():
    chk = ho.check_poses(PAPER, np.zeros((2, 6)), [0.5, 7.0])
    assert chk.ok.tolist() == [True, False]
    (v,) = [v for v in chk.violations() if v.measure == "delta_max"]
    assert v.value == 7.0 and v.limit == pytest.approx(1.0, abs=1e-8)
