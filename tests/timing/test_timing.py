"""Time-optimal actuator profiles (TOPP-RA): limits, rest to rest, on the path, durations."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import hybrid_opt as ho
from conftest import PROBLEMS
from hybrid_opt.cli import main
from hybrid_opt.errors import TimingError
from hybrid_opt.outputs._files import PROFILE_COLUMNS, read_path_csv
from hybrid_opt.planners._greedy import plan_greedy
from hybrid_opt.planners._nominal import nominal_path
from hybrid_opt.planners._optimal import plan_optimal
from hybrid_opt.runs._pipeline import timing_path
from hybrid_opt.testing import spline_between
from hybrid_opt.timing._legs import path_bounds
from hybrid_opt.timing._time_optimal import time_optimal_profile

TOL = 1e-9  # relative tolerance of the limit checks (hybrid_opt.timing._verify.LIMIT_RTOL)


def _profile(out, method):
    return read_path_csv(out / f"{method}_profile.csv")


def _cols(prof, letter):
    return np.column_stack([prof[f"{letter}{i}"] for i in range(1, 10)])


@pytest.mark.parametrize("method", ["greedy", "optimal", "optimal_fast"])
def test_paper_profiles_honour_limits_and_rest(paper_run, paper, method):
    outcome, out, summary = paper_run
    assert outcome.runs[method].result.certified
    prof = _profile(out, method)
    assert list(prof) == PROFILE_COLUMNS
    t, u = prof["t"], prof["u"]
    legs, v, a = _cols(prof, "l"), _cols(prof, "v"), _cols(prof, "a")
    assert np.all(np.abs(v) <= paper.v_max * (1 + TOL))
    assert np.all(np.abs(a) <= paper.a_max * (1 + TOL))
    assert np.max(np.abs(v)) > 0.9 * paper.v_max.max()  # time-optimal: some actuator at v_max
    # rest to rest, from start to goal, one row per control period
    assert u[0] == 0 and u[-1] == pytest.approx(1.0, abs=1e-12)
    assert np.all(np.abs(v[0]) < 1e-9) and np.all(np.abs(v[-1]) < 1e-6)
    np.testing.assert_allclose(np.diff(t)[:-1], 1 / paper.timing.rate_hz, atol=1e-12)
    assert np.all(np.diff(u) >= -1e-12)
    m = summary[method]
    assert m["duration_s"] == pytest.approx(t[-1])
    assert m["duration_lower_bound_s"] <= m["duration_s"] < m["duration_naive_s"]
    # v and a are the time derivatives of l (central differences, 10 ms steps)
    dt = np.diff(t)[0]
    inner = slice(1, -2)
    fd_v = (legs[2:] - legs[:-2]) / (2 * dt)
    np.testing.assert_allclose(fd_v[inner], v[1:-1][inner], atol=0.05 * paper.v_max.max())
    fd_a = (v[2:] - v[:-2]) / (2 * dt)
    assert np.median(np.abs(fd_a - a[1:-1])) < 0.02 * paper.a_max.max()
    assert m["replay_position_error_mm"] < 1e-6 and m["replay_angle_error_rad"] < 1e-8


def test_paper_profile_legs_on_certified_path(paper_run, paper):
    """The optimal profile's legs, recomputed from its u through the spline control points in
    summary.json (independently of the planner), are the certified path's legs."""
    _, out, summary = paper_run
    prof = _profile(out, "optimal")
    off, d = spline_between(summary["optimal"])(prof["u"])
    poses = ho.nominal_poses(paper.start, paper.goal, prof["u"])
    poses[:, :3] += off
    np.testing.assert_allclose(paper.robot.leg_lengths(poses, d), _cols(prof, "l"), atol=1e-9)


def test_paper_durations_order(paper_run):
    _, _, s = paper_run
    greedy, optimal, fast = (s[m]["duration_s"] for m in ("greedy", "optimal", "optimal_fast"))
    assert fast < optimal < greedy
    assert optimal < s["optimal"]["duration_naive_s"]
    assert s["nominal"]["duration_s"] is None and "not certified" in s["nominal"]["timing"]


def test_plots_written(paper_run, tmp_path):
    _, out, _ = paper_run
    for name in ("platforms.png", "delta.png", "measures.png", "profiles.png"):
        assert (out / name).stat().st_size > 10_000
    rc = main(
        [
            "solve",
            str(PROBLEMS / "nominal_ok.yaml"),
            "--method",
            "nominal",
            "--out",
            str(tmp_path / "np"),
            "--no-plots",
        ]
    )
    assert rc == 0
    assert not list((tmp_path / "np").glob("*.png"))
    assert (tmp_path / "np" / "nominal_profile.csv").exists()


def _drawn_figures(monkeypatch):
    """Capture each figure the plotting module saves (drawn once, with its own margins)."""
    import hybrid_opt.outputs._figure_draw as drawing
    import hybrid_opt.outputs._figures as plotting

    figs = []
    save = drawing._save

    def keep(fig, target, *args):
        figs.append((target.name, fig))
        return save(fig, target, *args)

    monkeypatch.setattr(drawing, "_save", keep)
    return plotting, figs


def _assert_text_inside_and_apart(name, fig):
    """Every visible text of the figure lies inside it, and no axes' labels run into the
    plotting area of another axes (what bbox_inches="tight" used to guarantee)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.text import Text

    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    r = canvas.get_renderer()
    box = fig.bbox

    def inside(bb, what):
        assert bb.x0 >= box.x0 - 1 and bb.x1 <= box.x1 + 1, (name, what, bb)
        assert bb.y0 >= box.y0 - 1 and bb.y1 <= box.y1 + 1, (name, what, bb)

    for t in fig.get_children():  # the figure's title
        if isinstance(t, Text) and t.get_visible() and t.get_text().strip():
            inside(t.get_window_extent(r), t.get_text())
    for a in fig.axes:  # ticks and their labels as drawn, axis labels, titles, offsets
        inside(a.get_tightbbox(r), a.get_title() or a.get_ylabel())
    for a in fig.axes:
        tight = a.get_tightbbox(r)
        for b in fig.axes:
            if b is not a:
                inter = tight.intersection(tight, b.bbox)
                assert inter is None or inter.width < 2 or inter.height < 2, (name, a, b)


def test_figures_keep_their_text_inside(paper_run, tmp_path, monkeypatch):
    """Fixed margins computed from the text fit a long problem name, wide and
    offset tick labels, and a jerk row."""
    from types import SimpleNamespace

    outcome, _, _ = paper_run
    problem = outcome.problem.replace(name="a-rather-long-problem-name " * 6)
    monkeypatch.setenv("HYBRID_OPT_PARALLEL", "0")  # every figure drawn here, to be captured
    plotting, figs = _drawn_figures(monkeypatch)
    plotting.plot_results(tmp_path / "f", problem, outcome.results, outcome.profiles)
    prof = outcome.profiles["optimal"]
    odd = SimpleNamespace(
        t=prof.t,
        legs=prof.legs * 1e4 - 3.3e6,  # 7-digit negative lengths
        speeds=prof.speeds * 1e-7,  # tiny: a multiplier above the axes
        accels=1.0 + prof.accels * 1e-9,  # an offset text
        jerks=np.linspace(-123456.0, 98765.0, len(prof.t)),
        duration_s=prof.duration_s,
    )
    from hybrid_opt.outputs._figure_draw import draw_one

    draw_one(
        tmp_path / "f", "profiles", plotting.profiles_data(problem, {"optimal": prof, "odd": odd})
    )
    assert {n for n, _ in figs} == {"platforms.png", "delta.png", "measures.png", "profiles.png"}
    for name, fig in figs:
        _assert_text_inside_and_apart(name, fig)


@pytest.mark.parametrize("name", ["nominal_ok.yaml", "detour.yaml", "greedy_fails.yaml"])
def test_suite_profiles(name):
    problem = ho.load_problem(PROBLEMS / name)
    res = plan_optimal(problem)
    path, why = timing_path(problem, res)
    assert path is not None, why
    prof = time_optimal_profile(problem, path)
    assert prof.max_speed_ratio <= 1 + TOL and prof.max_accel_ratio <= 1 + TOL
    assert prof.duration_lower_bound_s <= prof.duration_s < prof.duration_naive_s
    assert np.all(np.abs(prof.speeds[[0, -1]]) < 1e-6)
    assert prof.max_leg_error < 1e-9


def test_greedy_spline_that_breaks_is_refined_before_it_is_timed():
    """On the detour case the C2 interpolation of the greedy samples alone overshoots the
    stroke limit (it is never timed as if it were certified); refined, it is certified."""
    from hybrid_opt.planners._greedy import timed_greedy_path

    problem = ho.load_problem(PROBLEMS / "detour.yaml")
    greedy = plan_greedy(problem)
    plain = timed_greedy_path(problem, greedy.path, rounds=0)
    assert not plain.certified and "leg 1 below its stroke limit" in plain.certificate.reason()
    path, why = timing_path(problem, greedy)
    assert why == "" and len(path.u) > len(greedy.path.u)
    assert ho.certify_path(problem, path)[0].certified


def test_a_path_topp_ra_cannot_time_is_a_clear_error():
    problem = ho.load_problem(PROBLEMS / "nominal_ok.yaml")
    path = nominal_path(problem)

    def broken(u):  # a path whose curvature is undefined over part of its length
        q, dq, ddq = path.derivatives(u)
        ddq = ddq.copy()
        ddq[(u > 0.5) & (u < 0.52)] = np.nan
        return q, dq, ddq

    with pytest.raises(
        TimingError,
        match=r"TOPP-RA could not time the nominal path: the path's derivatives or the limits "
        r"are not finite \(or not positive\) \(from s = 0\.50",
    ):
        time_optimal_profile(problem, replace(path, derivatives=broken))


def test_naive_and_lower_bound_formulas(paper):
    """The naive duration of a path at constant speed ds/dt = 1/T, checked on the septic
    path by sampling it with the formula's T."""
    res = plan_optimal(paper)
    naive, lower = path_bounds(paper.robot, res.path, paper.v_max, paper.a_max)
    u = np.linspace(0, 1, 2001)
    _, dl, ddl = paper.robot.leg_derivatives(*res.path.derivatives(u))
    assert np.max(np.abs(dl) / naive / paper.v_max) <= 1 + 1e-9
    assert np.max(np.abs(ddl) / naive**2 / paper.a_max) <= 1 + 1e-9
    assert np.isclose(
        max(np.max(np.abs(dl) / naive / paper.v_max), np.max(np.abs(ddl) / naive**2 / paper.a_max)),
        1.0,
    )
    assert 0 < lower < naive


def test_leg_derivatives_against_differences(paper):
    res = plan_optimal(paper)
    u = np.linspace(0.02, 0.98, 40)
    _, dl, ddl = paper.robot.leg_derivatives(*res.path.derivatives(u))
    h = 1e-4
    lp, l0, lm = (paper.robot.leg_lengths(*res.path.curve(u + k * h)) for k in (1, 0, -1))
    np.testing.assert_allclose((lp - lm) / (2 * h), dl, atol=1e-5)
    np.testing.assert_allclose((lp - 2 * l0 + lm) / h**2, ddl, atol=1e-2)


def test_start_equal_goal_is_a_still_profile(paper):
    """No motion: every method certifies and its profile is one row at rest, duration 0."""
    problem = paper.replace(goal=paper.start.copy())
    for res in (plan_greedy(problem), plan_optimal(problem)):
        path, why = timing_path(problem, res)
        assert path is not None, why
        prof = time_optimal_profile(problem, path)
        assert prof.duration_s == 0.0 and len(prof.t) == 1
        assert np.all(prof.speeds == 0) and np.all(prof.accels == 0)
        np.testing.assert_allclose(prof.legs[0], problem.robot.leg_lengths(*path.curve([1.0]))[0])


def test_platform_centres_of_the_figures():
    """E's centre is the end-effector point less R_E tool_offset (a robot with a tool)."""
    import yaml
    from scipy.spatial.transform import Rotation

    from hybrid_opt.outputs._figures import platform_centres

    data = yaml.safe_load((PROBLEMS / "robots" / "default.yaml").read_text())
    robot = ho.problem.robot_from_dict({**data, "tool_offset": [5, -3, 40]})
    rng = np.random.default_rng(2)
    poses = rng.uniform(-1, 1, (20, 6)) * [30, 30, 30, 0.2, 0.2, 0.3]
    _, e = platform_centres(robot, poses, 0.4)
    g = robot.geometry
    tip = poses[:, :3] + [0, 0, g.h_hex + g.h_tri] + g.tool_offset
    r = Rotation.from_euler("XYZ", poses[:, 3:]).as_matrix()
    np.testing.assert_allclose(e, tip - r @ g.tool_offset, atol=1e-9)


def test_the_ds_dt_caps_are_tried_in_turn(monkeypatch):
    """A TOPP-RA failure at one ds/dt cap (rounding near a stop) is tried again at the next
    cap of S_RATE_CAPS; the first that works is kept."""
    import hybrid_opt.timing._time_optimal as timing
    import hybrid_opt.timing._topp as topp

    problem = ho.load_problem(PROBLEMS / "nominal_ok.yaml")
    path = nominal_path(problem)
    real, caps = topp.topp_ra, []

    def first_fails(grid, dl, ddl, v, a, s_cap, extra=None):
        caps.append(s_cap)
        if len(caps) == 1:
            return topp.ToppResult(topp.ToppCode.FORWARD_FAILED, stage=3)
        return real(grid, dl, ddl, v, a, s_cap, extra)

    monkeypatch.setattr(topp, "topp_ra", first_fails)
    prof = time_optimal_profile(problem, path)
    assert len(caps) == 2 and prof.duration_s > 0
    lower = prof.duration_lower_bound_s
    assert caps == pytest.approx([c / lower for c in timing.S_RATE_CAPS[:2]])
