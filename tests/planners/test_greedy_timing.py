"""The spline a certified greedy path is timed along: refined where it overshoots, then
certified and timed."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from conftest import PROBLEMS
from hybrid_opt.certify import certify_path
from hybrid_opt.planners._greedy import (
    _bisected,
    plan_greedy,
    smoothed_greedy_path,
    timed_greedy_path,
)
from hybrid_opt.problem._loading import problem_from_dict
from hybrid_opt.runs._pipeline import time_result, timing_path


def _problem(name: str, start, goal):
    """A paper-like problem (the default robot, 101 samples, Delta = 0.5)."""
    return problem_from_dict(
        {
            "name": name,
            "robot": "robots/default.yaml",
            "start": start,
            "goal": goal,
            "samples": 101,
            "delta": 0.5,
            "delta_bounds": [0, 1],
            "margins": {"det_hex_ratio": 0.1, "det_tri_ratio": 0.1, "stroke": 0},
            "detour": {"max_offset": 20},
            "timing": {"rate_hz": 100},
        },
        base_dir=PROBLEMS,
    )


@pytest.fixture(scope="module")
def overshoot():
    """A motion whose greedy path rides on the upper stroke limit after its serial repairs:
    the spline through its samples alone breaks that limit between samples."""
    problem = _problem(
        "overshoot",
        [0.364, 17.105, 11.8, 0.054, 0.005, -0.07],
        [111.5923, -23.6073, 41.3328, 0.2082, -0.2253, 0.1402],
    )
    result = plan_greedy(problem)
    return problem, result


def test_the_first_spline_overshoots_a_stroke_limit(overshoot):
    problem, result = overshoot
    assert result.certified and result.info.serial_repairs > 0
    cert, _ = certify_path(problem, smoothed_greedy_path(problem, result.path))
    assert not cert.certified
    over = [v for v in cert.violations if v.measure == "stroke_max"]
    assert over and over[0].value > problem.robot.leg_max[over[0].leg - 1]
    assert 0.5 < over[0].u_from < 1.0


def test_the_refined_spline_is_certified_and_timed(overshoot):
    problem, result = overshoot
    spline = timed_greedy_path(problem, result.path)
    assert spline.certified and 1 <= spline.rounds <= 5 and 0 < spline.added <= 40
    assert len(spline.path.u) == len(result.path.u) + spline.added
    # certified again, independently of the refinement's own certificate
    cert, _ = certify_path(problem, spline.path)
    assert cert.certified and cert.proof.proven and cert.min_stroke_margin >= 0.0
    path, why = timing_path(problem, result)
    assert why == "" and np.array_equal(path.u, spline.path.u)
    timed = time_result(problem, result)
    assert timed.note == "ok" and timed.profile is not None
    prof = timed.profile
    assert prof.max_leg_error < 1e-6  # the profile follows the certified spline's legs
    assert prof.max_speed_ratio <= 1 + 1e-9 and prof.max_accel_ratio <= 1 + 1e-9
    # the profile's legs are the certified spline's legs at the profile's u
    legs = problem.robot.leg_lengths(*path.curve(np.clip(prof.u, 0.0, 1.0)))
    np.testing.assert_allclose(prof.legs, legs, atol=1e-6)


def test_the_refined_spline_passes_through_the_greedy_samples(overshoot):
    problem, result = overshoot
    greedy = result.path
    spline = timed_greedy_path(problem, greedy).path
    poses, deltas = spline.curve(greedy.u)
    np.testing.assert_allclose(poses, greedy.poses, rtol=0, atol=1e-9)
    np.testing.assert_allclose(deltas, greedy.deltas, rtol=0, atol=1e-12)
    # ... and through the greedy polyline at the added knots
    added = np.setdiff1d(spline.u, greedy.u)
    assert len(added) > 0 and np.all((added > 0) & (added < 1))
    p_spline, d_spline = spline.curve(added)
    p_line, d_line = greedy.curve(added)
    np.testing.assert_allclose(p_spline, p_line, rtol=0, atol=1e-9)
    np.testing.assert_allclose(d_spline, d_line, rtol=0, atol=1e-12)
    # C2 at an added knot: value, slope and curvature agree from both sides
    k = added[len(added) // 2]
    below = spline.derivatives(np.array([k - 1e-9]))
    above = spline.derivatives(np.array([k + 1e-9]))
    for order, tol in ((0, 1e-6), (1, 1e-3), (2, 1.0)):
        np.testing.assert_allclose(below[order], above[order], rtol=1e-6, atol=tol)


def test_the_refined_spline_pickles_as_its_call(overshoot):
    problem, result = overshoot
    spline = timed_greedy_path(problem, result.path).path
    again = pickle.loads(pickle.dumps(spline))
    uu = np.linspace(0.0, 1.0, 333)
    for a, b in zip(spline.curve(uu), again.curve(uu), strict=True):
        np.testing.assert_array_equal(a, b)


def test_a_spline_that_needs_no_refinement_keeps_the_samples(paper):
    result = plan_greedy(paper)
    spline = timed_greedy_path(paper, result.path)
    assert spline.certified and spline.rounds == 0 and spline.added == 0
    np.testing.assert_array_equal(spline.path.u, result.path.u)


def test_bisection_takes_the_failing_intervals_and_their_neighbours():
    x = np.array([0.0, 0.1, 0.2, 0.3, 0.4, 0.5])
    np.testing.assert_allclose(_bisected(x, [(0.22, 0.24)]), [0.15, 0.25, 0.35])
    np.testing.assert_allclose(_bisected(x, [(0.0, 0.01)]), [0.05, 0.15])
    np.testing.assert_allclose(_bisected(x, [(0.45, 0.5), (0.01, 0.02)]), [0.05, 0.15, 0.35, 0.45])
