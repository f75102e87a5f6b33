"""TOPP-RA in numpy (:mod:`hybrid_opt.timing._topp`) against toppra itself, the reference:
the same controllable sets and durations on the paper's paths, the limits held at the
grid points, and failures that say where."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import ROOT
from hybrid_opt.planners._greedy import plan_greedy
from hybrid_opt.planners._optimal import plan_optimal
from hybrid_opt.runs._pipeline import timing_path
from hybrid_opt.testing import toppra_reference
from hybrid_opt.timing._law import _time_law
from hybrid_opt.timing._topp import ToppCode, topp_ra


@pytest.fixture(scope="module", params=["greedy", "optimal", "optimal_fast"])
def timed_path(request, paper):
    plan = {
        "greedy": plan_greedy,
        "optimal": plan_optimal,
        "optimal_fast": lambda p: plan_optimal(p, objective="fast"),
    }[request.param]
    path, why = timing_path(paper, plan(paper))
    assert path is not None, why
    return path


@pytest.mark.parametrize("points", [201, 801])
def test_the_same_sets_and_duration_as_toppra(paper, timed_path, points):
    grid = np.linspace(0.0, 1.0, points)
    _, dl, ddl = paper.robot.leg_derivatives(*timed_path.derivatives(grid))
    cap = 20.0
    mine = topp_ra(grid, dl, ddl, paper.v_max, paper.a_max, cap)
    assert mine.code is ToppCode.OK and mine.stage is None
    sd, k, _ = toppra_reference(paper, timed_path, grid, cap)
    # toppra keeps each forward step 0.01 % below the largest (its safety factor) and its
    # sets carry its LP solver's tolerance: a few 1e-7 of the squared speeds
    scale = np.maximum(1.0, np.abs(k))
    assert np.max(np.abs(mine.controllable - k) / scale) < 1e-6
    ours, theirs = (_time_law(grid, s)[0][-1] for s in (mine.sd, sd))
    # both forward passes are greedy; where the greedy spline nearly stops (ds/dt -> 0 at a
    # sharp bend) toppra's lowered steps happen to leave a little more room: 0.04 % on the
    # greedy spline at 201 points, 2e-7 elsewhere
    assert ours == pytest.approx(theirs, rel=5e-4)


def test_the_limits_hold_at_the_grid_points_and_each_step_is_the_largest(paper, timed_path):
    """At every grid point the speeds are within v_max and, with each interval's constant
    d2s/dt2, the accelerations within a_max at both of its ends (the interpolation
    discretisation); and each interval's d2s/dt2 is the largest its stage allows."""
    grid = np.linspace(0.0, 1.0, 301)
    _, dl, ddl = paper.robot.leg_derivatives(*timed_path.derivatives(grid))
    res = topp_ra(grid, dl, ddl, paper.v_max, paper.a_max)
    x = res.sd**2
    ds = np.diff(grid)
    u = np.diff(x) / (2 * ds)
    rtol = 1e-9
    assert np.all(np.abs(dl) * res.sd[:, None] <= paper.v_max * (1 + rtol))
    for at, xx in ((slice(0, -1), x[:-1]), (slice(1, None), x[1:])):
        acc = dl[at] * u[:, None] + ddl[at] * xx[:, None]
        assert np.all(np.abs(acc) <= paper.a_max * (1 + rtol) + 1e-9)
    # one stage, by brute force: a larger u breaks a limit or leaves the controllable set
    i = int(np.argmax(u))
    bigger = u[i] + 1e-6 * max(1.0, abs(u[i]))
    x_next = x[i] + 2 * ds[i] * bigger
    acc_now = dl[i] * bigger + ddl[i] * x[i]
    acc_next = dl[i + 1] * bigger + ddl[i + 1] * x_next
    over = np.any(np.abs(acc_now) > paper.a_max) or np.any(np.abs(acc_next) > paper.a_max)
    assert over or x_next > res.controllable[i + 1, 1]


def test_fine_grids_need_no_retry(paper, timed_path, monkeypatch):
    """The forward pass's tolerance is the rounding of its bounds: at 16,001 points (ds =
    6e-5, where a tolerance on u alone failed every ds/dt cap) no state is lowered."""
    import hybrid_opt.timing._topp as topp

    monkeypatch.setattr(topp, "MAX_TRIES", 0)
    grid = np.linspace(0.0, 1.0, 16001)
    _, dl, ddl = paper.robot.leg_derivatives(*timed_path.derivatives(grid))
    assert topp_ra(grid, dl, ddl, paper.v_max, paper.a_max, 20.0).ok


def test_a_row_with_a_negligible_u_term_is_a_row_without_u():
    """|P| = 1e-13 beside |Q| = 1: the row is |Q x| <= a (with m, h ~ 1e13, h - m x at the
    ends of K was a difference of huge numbers: 18 % slower in a random case)."""
    grid = np.linspace(0.0, 1.0, 201)
    s = grid[:, None]
    dl = np.hstack([100 * np.cos(3 * s), 50 * np.ones_like(s)])
    ddl = np.hstack([-300 * np.sin(3 * s), np.ones_like(s)])
    tiny, zero = dl.copy(), dl.copy()
    tiny[100, 1], zero[100, 1] = 1e-13, 0.0
    v, a = np.array([40.0, 40.0]), np.array([80.0, 80.0])
    d_tiny, d_zero = (
        _time_law(grid, topp_ra(grid, x, ddl, v, a, 20.0).sd)[0][-1] for x in (tiny, zero)
    )
    assert d_tiny == pytest.approx(d_zero, rel=1e-9)


def test_the_cap_bounds_ds_dt():
    """Legs that do not move: only the cap bounds ds/dt, which the profile then reaches."""
    grid = np.linspace(0.0, 1.0, 51)
    dl = np.zeros((51, 9))
    ddl = np.zeros((51, 9))
    res = topp_ra(grid, dl, ddl, np.ones(9), np.ones(9), s_cap=3.0)
    assert res.ok
    assert np.max(res.sd) == pytest.approx(3.0)


def test_a_straight_line_has_the_bang_bang_profile():
    """One leg moving 100 mm in a straight line (l = 100 s): the time-optimal rest-to-rest
    motion under |v| <= 50 mm/s, |a| <= 100 mm/s^2 accelerates for 0.5 s, cruises for
    1.5 s and brakes for 0.5 s: 2.5 s in all."""
    grid = np.linspace(0.0, 1.0, 2001)
    dl = np.full((2001, 1), 100.0)
    ddl = np.zeros((2001, 1))
    res = topp_ra(grid, dl, ddl, np.array([50.0]), np.array([100.0]))
    assert res.ok
    duration = _time_law(grid, res.sd)[0][-1]
    assert duration == pytest.approx(2.5, rel=1e-3)
    assert np.max(res.sd) * 100.0 == pytest.approx(50.0)


def test_non_finite_derivatives_are_refused_with_where():
    grid = np.linspace(0.0, 1.0, 11)
    dl = np.ones((11, 9))
    dl[7, 3] = np.nan
    res = topp_ra(grid, dl, np.zeros((11, 9)), np.ones(9), np.ones(9))
    assert res.code is ToppCode.NOT_FINITE and res.stage == 7 and res.sd is None
    assert not res.ok


def test_limits_that_are_not_positive_numbers_are_refused():
    grid = np.linspace(0.0, 1.0, 11)
    dl, ddl = np.ones((11, 9)), np.zeros((11, 9))
    for v, a in ((np.ones(9), np.full(9, np.nan)), (-np.ones(9), np.ones(9))):
        assert topp_ra(grid, dl, ddl, v, a).code is ToppCode.NOT_FINITE


def test_legs_that_never_move_need_a_cap():
    grid = np.linspace(0.0, 1.0, 11)
    res = topp_ra(grid, np.zeros((11, 9)), np.zeros((11, 9)), np.ones(9), np.ones(9))
    assert res.code is ToppCode.UNBOUNDED and res.stage == 0 and not res.ok


# --- second-order rows: the legs' forces under a moving load -----------------------------------


@pytest.fixture(scope="module")
def payload_rows():
    """payload.yaml's optimal path and its force rows on a 301-point grid."""
    import hybrid_opt as ho
    from hybrid_opt.timing._time_optimal import _force_rows

    problem = ho.load_problem(ROOT / "problems" / "payload.yaml")
    path, why = timing_path(problem, plan_optimal(problem))
    assert path is not None, why
    grid = np.linspace(0.0, 1.0, 301)
    _, dl, ddl = problem.robot.leg_derivatives(*path.derivatives(grid))
    return problem, path, grid, dl, ddl, _force_rows(problem, path, grid)


def test_force_rows_hold_at_the_grid_points_on_both_ends_of_each_interval(payload_rows):
    problem, _, grid, dl, ddl, (a, b, c, cap) = payload_rows
    res = topp_ra(grid, dl, ddl, problem.v_max, problem.a_max, 50.0, (a, b, c, cap))
    assert res.ok, res.code
    x = res.sd**2
    u = np.diff(x) / (2 * np.diff(grid))
    at_start = a[:-1] * u[:, None] + b[:-1] * x[:-1, None] + c[:-1]
    at_end = a[1:] * u[:, None] + b[1:] * x[1:, None] + c[1:]
    worst = max(np.max(np.abs(at_start) / cap), np.max(np.abs(at_end) / cap))
    assert worst <= 1 + 1e-9
    assert worst > 0.999  # the forces bind somewhere: the rows are not idle
    plain = topp_ra(grid, dl, ddl, problem.v_max, problem.a_max, 50.0)
    slower, faster = (_time_law(grid, r.sd)[0][-1] for r in (res, plain))
    assert slower > faster * 1.01  # the force rows cost time on this path


def test_force_rows_give_the_controllable_sets_of_a_linear_program(payload_rows):
    """An independent backward pass: each controllable set's upper end by scipy's linprog
    (maximise x subject to every row of the stage, its speed bound and ``x + 2 ds u`` within
    the next set), against the sets of the Fourier-Motzkin elimination."""
    from scipy.optimize import linprog

    problem, _, grid, dl, ddl, (a, b, c, cap) = payload_rows
    s_cap = 50.0
    res = topp_ra(grid, dl, ddl, problem.v_max, problem.a_max, s_cap, (a, b, c, cap))
    assert res.ok
    k = res.controllable
    ds = np.diff(grid)
    acc, v = problem.a_max, problem.v_max
    checked = 0
    for i in range(len(ds) - 1, -1, -1):
        # rows P u + Q x + K in [-bound, bound] at s_i and, through x_{i+1}, at s_{i+1}
        p_rows = np.concatenate([dl[i], dl[i + 1] + 2 * ds[i] * ddl[i + 1]])
        q_rows = np.concatenate([ddl[i], ddl[i + 1]])
        k_rows = np.zeros(18)
        bound = np.concatenate([acc, acc])
        p_rows = np.concatenate([p_rows, a[i], a[i + 1] + 2 * ds[i] * b[i + 1]])
        q_rows = np.concatenate([q_rows, b[i], b[i + 1]])
        k_rows = np.concatenate([k_rows, c[i], c[i + 1]])
        bound = np.concatenate([bound, cap, cap])
        a_ub = np.vstack(
            [
                np.column_stack([p_rows, q_rows]),
                -np.column_stack([p_rows, q_rows]),
                [[2 * ds[i], 1.0]],  # x + 2 ds u <= K_{i+1} top
                [[-2 * ds[i], -1.0]],  # ... >= K_{i+1} bottom
            ]
        )
        b_ub = np.concatenate([bound - k_rows, bound + k_rows, [k[i + 1, 1]], [-k[i + 1, 0]]])
        x_speed = min(1.0 / np.max(np.abs(dl[i]) / v) ** 2, s_cap**2)
        lp = linprog(
            [0.0, -1.0], A_ub=a_ub, b_ub=b_ub, bounds=[(None, None), (0.0, x_speed)], method="highs"
        )
        assert lp.status == 0, (i, lp.message)
        assert k[i, 1] == pytest.approx(lp.x[1], rel=1e-6, abs=1e-9), i
        checked += 1
    assert checked == len(ds)


def test_a_static_offset_narrows_the_rows():
    """|A u + B x + C| <= F: an offset C takes room from one side; with C = F at rest the
    path cannot move at all on that side (no u > 0 where A > 0)."""
    grid = np.linspace(0.0, 1.0, 51)
    dl = np.ones((51, 1))
    ddl = np.zeros((51, 1))
    free = topp_ra(grid, dl, ddl, [10.0], [5.0])
    a, b, c = np.ones((51, 1)), np.zeros((51, 1)), np.full((51, 1), 0.5)
    narrowed = topp_ra(grid, dl, ddl, [10.0], [5.0], np.inf, (a, b, c, np.array([1.0])))
    assert free.ok and narrowed.ok
    t_free = _time_law(grid, free.sd)[0][-1]
    t_narrow = _time_law(grid, narrowed.sd)[0][-1]
    # bang-bang under |u| <= 5 against u in [-1.5, 0.5]: slower, and exactly as theory says
    assert t_narrow > t_free
    x = narrowed.sd**2
    u = np.diff(x) / (2 * np.diff(grid))
    assert u.max() <= 0.5 + 1e-9 and u.min() >= -1.5 - 1e-9
