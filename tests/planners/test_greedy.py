"""The paper's greedy planner on the problem suite, re-checked independently."""

from __future__ import annotations

import numpy as np
import pytest

import hybrid_opt as ho
from conftest import PROBLEMS
from hybrid_opt.certify._condition import check_poses
from hybrid_opt.planners._greedy import detour_offsets, plan_greedy


def test_paper_needs_the_serial_method(paper, paper_run):
    res = paper_run[0].results["greedy"]
    assert res.certified
    assert res.info.serial_repairs > 0 and res.info.detour_samples == 0
    assert res.info.first_repair_u == pytest.approx(0.69, abs=0.011)
    d = res.path.deltas[:, 0]
    assert np.all(d[:69] == 0.5)  # Delta kept until the stroke limit is met
    assert 0.2 < d[-1] < 0.45  # docs/model.md: a constant 0.25 works, 0.5 does not
    assert res.metrics(paper).to_dict()["max_offset"] == 0.0


def test_detour_case_has_a_sample_no_delta_repairs():
    problem = ho.load_problem(PROBLEMS / "detour.yaml")
    grid = np.linspace(*problem.delta_bounds, 2001)
    u = ho.sample_u(problem.samples)
    poses = ho.nominal_poses(problem.start, problem.goal, u)
    ok = check_poses(problem, np.repeat(poses, len(grid), axis=0), np.tile(grid, len(u)))
    repairable = ok.ok.reshape(len(u), len(grid)).any(axis=1)
    assert not repairable.all()
    bad = u[~repairable]
    assert 0.4 < bad[0] < 0.5
    # ... because leg 1 is too short there for every Delta
    k = int(np.flatnonzero(~repairable)[0])
    chk = check_poses(problem, np.repeat(poses[k : k + 1], len(grid), axis=0), grid)
    assert np.all(chk.legs[:, 0] < problem.robot.leg_min[0])
    res = plan_greedy(problem)
    assert res.certified and res.info.detour_samples > 0
    assert res.info.first_detour_u <= bad[0] + 1e-12
    m = res.metrics(problem).to_dict()
    assert 0 < m["max_offset"] <= problem.detour.max_offset


def test_greedy_failure_names_u_and_reason():
    problem = ho.load_problem(PROBLEMS / "greedy_fails.yaml")
    res = plan_greedy(problem)
    assert res.status == "failed" and not res.certified
    assert "at u = 0.560" in res.reason and "between samples" in res.reason


def test_yaw_across_fichter_is_proven_infeasible():
    problem = ho.load_problem(PROBLEMS / "yaw_infeasible.yaml")
    grid = np.linspace(*problem.delta_bounds, 101)
    goal = np.repeat(problem.goal[None], len(grid), axis=0)
    assert np.all(problem.robot.det_hex_ratio(goal, grid) < 0)
    assert problem.robot.det_hex_ratio(problem.start[None], 0.5)[0] > 0
    legs = problem.robot.leg_lengths(goal, grid)
    assert np.all((legs > problem.robot.leg_min) & (legs < problem.robot.leg_max))
    res = plan_greedy(problem)
    assert res.status == "infeasible"
    assert "det_hex_ratio changes sign" in res.reason


def test_start_out_of_stroke_names_legs():
    problem = ho.load_problem(PROBLEMS / "start_out_of_stroke.yaml")
    res = plan_greedy(problem)
    assert res.status == "infeasible"
    # proven for the scalar Delta of the greedy and, then, for every per-freedom Delta
    scope = "for every (Delta_z, Delta_alpha, Delta_beta) in [0, 1]^3 (proven)"
    assert f"the start breaks the singularity-free condition {scope}" in res.reason
    assert "leg 7 below its stroke limit" in res.reason


def test_detour_offsets_order():
    off = detour_offsets(3.0, 1.0)
    assert off.shape == (18, 3)
    np.testing.assert_array_equal(
        off[:6], [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]]
    )
    assert np.max(np.abs(off)) == 3.0
    assert detour_offsets(0.5, 1.0).shape == (0, 3)


def test_greedy_never_detours_at_the_goal():
    """The goal is kept: where only a detour would repair the last sample, greedy fails."""
    problem = ho.load_problem(PROBLEMS / "narrow_goal.yaml")
    res = plan_greedy(problem)
    assert res.status == "failed" and "at u = 1.000" in res.reason
    np.testing.assert_allclose(res.path.poses[-1], problem.goal, atol=1e-12)
    np.testing.assert_allclose(res.path.poses[0], problem.start, atol=1e-12)


def test_the_clamped_cubic_is_scipys():
    """The greedy path's spline (numpy, no scipy.interpolate at run time) against scipy's
    ``CubicSpline(bc_type="clamped")``: the same coefficients and derivatives to rounding,
    zero slope at both ends, through every sample."""
    from scipy.interpolate import CubicSpline

    from hybrid_opt.paths._splines import ClampedCubic

    rng = np.random.default_rng(7)
    for n in (2, 3, 4, 5, 101):
        x = np.sort(rng.uniform(0.0, 1.0, n))
        x[0], x[-1] = 0.0, 1.0
        y = rng.normal(size=(n, 3)) * 10
        ours, theirs = ClampedCubic(x, y), CubicSpline(x, y, bc_type="clamped")
        assert np.allclose(ours.c, theirs.c, rtol=1e-10, atol=1e-9)
        t = np.linspace(-0.05, 1.05, 777)
        for k in range(4):
            assert np.allclose(ours(t, k), theirs(t, k), rtol=1e-10, atol=1e-8)
        assert np.allclose(ours(x), y, atol=1e-12)
        assert np.allclose(ours(np.array([0.0, 1.0]), 1), 0.0, atol=1e-12)
