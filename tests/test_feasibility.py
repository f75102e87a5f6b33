"""The singularity-free condition: every rule of it has a test that fails without the rule."""

from __future__ import annotations

import numpy as np

import hybrid_opt as ho
from hybrid_opt.feasibility import check_poses


def test_a_zero_ratio_breaks_the_condition_at_zero_margins(paper, monkeypatch):
    """Both ratios must keep home's positive sign. With zero margins, ``ratio >= margin``
    lets a ratio of exactly 0 (a singular pose) through; the sign rule must not."""
    problem = paper.replace(margins={"det_hex_ratio": 0.0, "det_tri_ratio": 0.0, "stroke": 0.0})
    robot = problem.robot
    real = type(robot).evaluate

    def singular_second(self, poses, delta=0.5):
        out = real(self, poses, delta)
        out["det_hex_ratio"][1] = 0.0  # the second pose sits on a singularity
        out["det_tri_ratio"][2] = 0.0  # the third on a tripod singularity
        return out

    monkeypatch.setattr(type(robot), "evaluate", singular_second)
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
