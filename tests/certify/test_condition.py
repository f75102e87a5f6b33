"""The singularity-free condition: every rule of it has a test that fails without the rule."""

from __future__ import annotations

import numpy as np

import hybrid_opt as ho
from hybrid_opt.certify import _condition
from hybrid_opt.certify._condition import check_poses


def test_a_zero_ratio_breaks_the_condition_at_zero_margins(paper, monkeypatch):
    """Both ratios must keep home's positive sign. With zero margins, ``ratio >= margin``
    lets a ratio of exactly 0 (a singular pose) through; the sign rule must not."""
    problem = paper.replace(margins={"det_hex_ratio": 0.0, "det_tri_ratio": 0.0, "stroke": 0.0})
    real = _condition.legs_and_ratios  # the kinematics check_poses evaluates

    def singular_second(robot, poses, delta=0.5, **kwargs):
        out = real(robot, poses, delta, **kwargs)
        out["det_hex_ratio"][1] = 0.0  # the second pose sits on a singularity
        out["det_tri_ratio"][2] = 0.0  # the third on a tripod singularity
        return out

    monkeypatch.setattr(_condition, "legs_and_ratios", singular_second)
    chk = check_poses(problem, np.zeros((3, 6)), 0.5)
    assert chk.ok.tolist() == [True, False, False]
    text = [v.describe() for v in chk.violations(np.array([0.0, 0.5, 1.0]))]
    assert any("det_hex_ratio not positive" in t and "u = 0.500" in t for t in text), text
    assert any("det_tri_ratio not positive" in t and "u = 1.000" in t for t in text), text


def test_margins_bound_the_ratios(paper):
    """A ratio below its margin breaks the condition (and above it does not)."""
    home = np.zeros((1, 6))
    ok = check_poses(paper, home, 0.5).ok[0]
    strict = paper.replace(margins={"det_hex_ratio": 1.01})  # home's ratio is 1
    assert ok and not check_poses(strict, home, 0.5).ok[0]
    assert isinstance(ho.Violation, type)


def test_delta_outside_its_bounds_breaks_the_condition(paper):
    """A curve whose Delta overshoots delta_bounds between samples (a spline can) is not
    singularity-free there, and the violation says so; the robot's API refuses such a
    Delta outright, certification evaluates it to report it."""
    narrow = paper.replace(delta_bounds=(0.2, 0.8))
    deltas = np.array([0.5, 0.85, 0.1])
    chk = check_poses(narrow, np.zeros((3, 6)), deltas)
    assert chk.ok.tolist() == [True, False, False]
    text = " ".join(v.describe() for v in chk.violations(np.array([0.0, 0.5, 1.0])))
    assert "Delta above delta_bounds" in text and "Delta below delta_bounds" in text
    with_slack = check_poses(narrow, np.zeros((1, 6)), 0.8 + 1e-12)  # rounding is not a breach
    assert with_slack.ok[0]
