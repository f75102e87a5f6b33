"""Jerk-limited profiles: the files' j_max, limits re-derived from the CSV, rest
to rest, durations against TOPP-RA's and monotone in j_max, an unset limit changes nothing,
failures are TimingErrors."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import yaml

import hybrid_opt as ho
from conftest import PROBLEMS
from hybrid_opt.errors import InputError, TimingError
from hybrid_opt.outputs._files import (
    JERK_COLUMNS,
    PROFILE_COLUMNS,
    read_path_csv,
    write_profile_csv,
)
from hybrid_opt.planners._optimal import plan_optimal
from hybrid_opt.runs._pipeline import time_result, timing_path
from hybrid_opt.timing._legs import leg_derivatives3
from hybrid_opt.timing._time_optimal import time_optimal_profile

RTOL = 1e-6  # the tolerance on the limits, relative


@pytest.fixture(scope="module")
def paper_path():
    problem = ho.load_problem(PROBLEMS / "paper.yaml")
    path, why = timing_path(problem, plan_optimal(problem))
    assert path is not None, why
    return problem, path


@pytest.fixture(scope="module")
def toppra(paper_path):
    problem, path = paper_path
    return time_optimal_profile(problem, path)


@pytest.fixture(scope="module")
def jerk_profiles(paper_path):
    problem, path = paper_path
    return {j: time_optimal_profile(problem, path, j_max=j) for j in (500.0, 1000.0, 5000.0)}


def _cols(table, letter):
    return np.column_stack([table[f"{letter}{i}"] for i in range(1, 10)])


# --- the files -------------------------------------------------------------------------------


def _problem(tmp_path, timing=None, **actuators):
    """The paper's problem with an inline robot whose actuators get ``actuators``."""
    robot = yaml.safe_load((PROBLEMS / "robots" / "default.yaml").read_text())
    robot["actuators"].update(actuators)
    doc = yaml.safe_load((PROBLEMS / "paper.yaml").read_text())
    doc["robot"] = robot
    if timing:
        doc.setdefault("timing", {}).update(timing)
    file = tmp_path / "p.yaml"
    file.write_text(yaml.safe_dump(doc))
    return ho.load_problem(file)


def test_j_max_in_robot_and_problem_files(tmp_path):
    base = ho.load_problem(PROBLEMS / "paper.yaml")
    assert base.j_max is None and base.robot.j_max is None
    with_robot = _problem(tmp_path, j_max=[800] * 6 + [900] * 3)
    np.testing.assert_array_equal(with_robot.j_max, [800] * 6 + [900] * 3)
    np.testing.assert_array_equal(with_robot.robot.j_max, [800] * 6 + [900] * 3)
    overridden = _problem(tmp_path, timing={"j_max": 1000}, j_max=800)
    np.testing.assert_array_equal(overridden.j_max, np.full(9, 1000.0))
    np.testing.assert_array_equal(overridden.robot.j_max, np.full(9, 800.0))
    np.testing.assert_array_equal(base.replace(timing={"j_max": 2000}).j_max, np.full(9, 2e3))


@pytest.mark.parametrize("bad", [0, -5, [1, 2], float("inf"), "fast"])
def test_j_max_validated(tmp_path, bad):
    with pytest.raises(InputError, match="j_max"):
        _problem(tmp_path, timing={"j_max": bad})
    with pytest.raises(InputError, match="j_max"):
        _problem(tmp_path, j_max=bad)


# --- the derivatives ---------------------------------------------------------------------------


def test_third_derivative_matches_finite_differences(paper_path):
    problem, path = paper_path
    u = np.linspace(0.05, 0.95, 19)
    h = 1e-5
    _, _, _, l3 = leg_derivatives3(problem.robot, path, u)
    _, _, ddl_p, _ = leg_derivatives3(problem.robot, path, u + h)
    _, _, ddl_m, _ = leg_derivatives3(problem.robot, path, u - h)
    np.testing.assert_allclose(l3, (ddl_p - ddl_m) / (2 * h), rtol=1e-4, atol=1e-4)


def test_path_without_third_derivative_is_a_timing_error(paper_path):
    problem, path = paper_path
    two_only = replace(path, derivatives=lambda uu: path.derivatives(uu))
    with pytest.raises(TimingError, match="third derivative"):
        time_optimal_profile(problem, two_only, j_max=1000.0)


# --- an unset limit changes nothing -----------------------------------------------------------


def test_unset_jerk_limit_changes_nothing(paper_path, toppra, tmp_path):
    problem, path = paper_path
    again = time_optimal_profile(problem, path, j_max=None)
    assert again.jerks is None and toppra.jerks is None
    for name in ("t", "u", "legs", "speeds", "accels"):
        np.testing.assert_array_equal(getattr(again, name), getattr(toppra, name))
    assert "duration_jerk_free_s" not in toppra.summary()
    csv = read_path_csv(write_profile_csv(tmp_path, "optimal", toppra))
    assert list(csv) == PROFILE_COLUMNS


# --- the jerk-limited profiles -----------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("j_max", [500.0, 1000.0, 5000.0])
def test_limits_from_the_csv(paper_path, jerk_profiles, tmp_path, j_max):
    problem, _ = paper_path
    prof = jerk_profiles[j_max]
    table = read_path_csv(write_profile_csv(tmp_path, "optimal", prof))
    assert list(table) == PROFILE_COLUMNS + JERK_COLUMNS
    t = table["t"]
    legs, v, a, j = (_cols(table, c) for c in "lvaj")
    v_max, a_max = problem.v_max, problem.a_max
    jm = np.full(9, j_max)
    # the columns themselves, and each one re-derived from the one before by finite
    # differences: by the mean value theorem a difference quotient over a period is a value
    # of the derivative inside it, so it is within the limit too
    for x, lim in ((v, v_max), (a, a_max), (j, jm)):
        assert np.all(np.abs(x) <= lim * (1 + RTOL))
    dt = np.diff(t)[:, None]
    for x, lim in ((legs, v_max), (v, a_max), (a, jm)):
        assert np.all(np.abs(np.diff(x, axis=0)) / dt <= lim * (1 + RTOL))
    # the columns are the time derivatives of each other (central differences; the jerk is
    # piecewise continuous, so its differences are compared in the mean over the profile)
    h = np.diff(t)[0]
    fd_a = (v[2:] - v[:-2]) / (2 * h)
    assert np.median(np.abs(fd_a - a[1:-1])) < 1e-3 * a_max.max()
    fd_j = (a[2:-1] - a[1:-2]) / h
    mid_j = 0.5 * (j[2:-1] + j[1:-2])
    assert np.mean(np.abs(fd_j - mid_j)) < 0.05 * j_max
    # the jerk limit is used (time-optimal), and the summary says so
    assert np.max(np.abs(j)) > 0.9 * j_max
    assert prof.max_jerk_ratio <= 1 + 1e-9
    assert prof.max_leg_error <= 1e-6 and prof.replay_position_error < 1e-6


@pytest.mark.slow
def test_rest_to_rest(jerk_profiles):
    for prof in jerk_profiles.values():
        assert prof.u[0] == 0 and prof.u[-1] == pytest.approx(1.0, abs=1e-12)
        for x in (prof.speeds, prof.accels):
            assert np.all(np.abs(x[0]) < 1e-9) and np.all(np.abs(x[-1]) < 1e-9)
        assert np.all(np.diff(prof.u) >= -1e-12)


@pytest.mark.slow
def test_durations_monotone_and_above_toppra(toppra, jerk_profiles):
    durations = [jerk_profiles[j].duration_s for j in (500.0, 1000.0, 5000.0)]
    assert durations[0] >= durations[1] >= durations[2] >= toppra.duration_s
    for prof in jerk_profiles.values():
        assert prof.duration_jerk_free_s == toppra.duration_s
    # the target: within 10 % of TOPP-RA's at 1000 mm/s^3 with a_max = 100 mm/s^2
    assert durations[1] <= 1.10 * toppra.duration_s


@pytest.mark.slow
def test_pipeline_summary_and_plot(paper_path, tmp_path):
    problem, _ = paper_path
    jerky = problem.replace(timing={"j_max": 1000})
    outcome = ho.run(jerky, ["optimal"], out=tmp_path / "run")
    summary = outcome.runs["optimal"].summary()
    assert summary["timing"] == "ok"
    assert summary["duration_jerk_free_s"] < summary["duration_s"]
    assert (tmp_path / "run" / "profiles.png").is_file()
    table = read_path_csv(tmp_path / "run" / "optimal_profile.csv")
    assert list(table) == PROFILE_COLUMNS + JERK_COLUMNS


def test_jerk_failure_is_not_timed(paper_path, monkeypatch):
    problem, _ = paper_path
    import hybrid_opt.timing._jerk as jerk

    def fail(*args, **kwargs):
        raise TimingError("the jerk stage's NLP did not converge (IPOPT: test)")

    monkeypatch.setattr(jerk, "solve_jerk_law", fail)
    outcome = time_result(problem.replace(timing={"j_max": 1000}), plan_optimal(problem))
    assert outcome.profile is None
    assert outcome.note.startswith("not timed: the jerk stage's NLP did not converge")


def test_still_path_with_jerk_limit(paper_path):
    problem, _ = paper_path
    still = problem.replace(goal=problem.start.copy(), timing={"j_max": 1000})
    path, why = timing_path(still, plan_optimal(still))
    assert path is not None, why
    prof = time_optimal_profile(still, path)
    assert prof.duration_s == 0.0 and len(prof.t) == 1
    assert prof.jerks is not None and np.all(prof.jerks == 0)
    assert prof.summary()["duration_jerk_free_s"] == 0.0


@pytest.mark.slow
def test_greedy_spline_piecewise_third_derivative(paper_path):
    """The greedy path is timed as a C2 cubic spline, whose third derivative is piecewise
    constant: l''' is taken on each interval's own side of a node, and the dense check
    (which samples both sides of every jump) passes."""
    from hybrid_opt.planners._greedy import plan_greedy

    problem, _ = paper_path
    path, why = timing_path(problem, plan_greedy(problem))
    assert path is not None, why
    prof = time_optimal_profile(problem, path, j_max=1000.0)
    assert prof.max_jerk_ratio <= 1 + 1e-9 and prof.max_accel_ratio <= 1 + 1e-9
    assert np.all(np.abs(prof.jerks) <= 1000.0 * (1 + RTOL))
    assert prof.duration_s >= prof.duration_jerk_free_s


# --- a short move, both ways -------------------------------------------------------------------


@pytest.fixture(scope="module")
def out_and_back():
    """The two segments of a 20 mm move along x and the same move back (nominal paths)."""
    from hybrid_opt.problem._task import task_from_dict

    doc = yaml.safe_load((PROBLEMS / "task_square.yaml").read_text())
    doc["robot"] = str(PROBLEMS / "robots" / "default.yaml")
    doc["waypoints"] = [
        [0, 0, 20, 0, 0, 0],
        {"pose": [20, 0, 20, 0, 0, 0], "dwell": 0.3},
        [0, 0, 20, 0, 0, 0],
    ]
    task = task_from_dict(doc, "out_and_back.yaml")
    out = []
    for seg in task.segments[:2]:
        path, why = timing_path(seg, ho.plan_nominal(seg))
        assert path is not None, why
        out.append((seg, path))
    return out


def test_seed_satisfies_the_exact_integration(out_and_back):
    """The NLP's seed is on its integration equalities, the rest start and stop included
    (trapezoidal durations were 77 % off the first interval's length, and IPOPT started
    there reported the return move infeasible)."""
    import hybrid_opt.timing._jerk as jerk

    captured = {}

    def spy(*args, **kwargs):
        captured["seed"], captured["nodes"] = args[8], args[9]
        raise TimingError("spy")

    for seg, path in out_and_back:
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(jerk, "solve_jerk_law", spy)
            with pytest.raises(TimingError, match="spy"):
                time_optimal_profile(seg, path, j_max=1000.0)
        x, a, u, T = captured["seed"]
        h = np.diff(captured["nodes"])
        assert x[0] == x[-1] == a[0] == a[-1] == 0.0
        assert np.all(x >= 0) and np.all(T > 0)
        dist = x[:-1] * T + a[:-1] * T**2 / 2 + u * T**3 / 6
        np.testing.assert_allclose(dist, h, rtol=1e-8)
        speed = x[:-1] + a[:-1] * T + u * T**2 / 2
        np.testing.assert_allclose(speed, x[1:], rtol=0, atol=1e-8 * x.max())
        np.testing.assert_allclose(a[:-1] + u * T, a[1:], rtol=0, atol=1e-8 * np.abs(a).max())


@pytest.mark.slow
@pytest.mark.parametrize("j_max", [1000.0, 5000.0, 10000.0])
def test_short_move_both_ways(out_and_back, j_max):
    """A move and the same move back are both timed, within the limits, in (nearly) the
    same time: the return failed with IPOPT's Infeasible_Problem_Detected at 1000 and
    5000 mm/s^3."""
    durations = []
    for seg, path in out_and_back:
        prof = time_optimal_profile(seg, path, j_max=j_max)
        assert prof.jerk_info["status"] == "Solve_Succeeded"
        assert prof.max_jerk_ratio <= 1 + 1e-9 and prof.max_accel_ratio <= 1 + 1e-9
        assert prof.max_speed_ratio <= 1 + 1e-9
        assert prof.duration_s >= prof.duration_jerk_free_s
        durations.append(prof.duration_s)
    assert durations[1] == pytest.approx(durations[0], rel=0.02)
