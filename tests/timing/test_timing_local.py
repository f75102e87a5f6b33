"""The local correction of TOPP-RA's constant-acceleration law: near the
time-optimal duration, within the limits everywhere, local, one model evaluation per point,
toppra imported lazily."""

from __future__ import annotations

import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

import hybrid_opt as ho
import hybrid_opt.timing._law as law_module
import hybrid_opt.timing._time_optimal as timing
from conftest import PROBLEMS
from hybrid_opt.planners._greedy import plan_greedy
from hybrid_opt.planners._optimal import plan_optimal
from hybrid_opt.runs._pipeline import timing_path
from hybrid_opt.timing._legs import _LegCache
from hybrid_opt.timing._time_optimal import time_optimal_profile
from hybrid_opt.timing._verify import LIMIT_RTOL

#: the duration must be within this of the time-optimal one (relative)
OPTIMALITY = 3e-3
#: the reference's grid (TOPP-RA's default grid on the paper's paths: 801 points)
REFERENCE_GRID = 8001


@pytest.fixture(scope="module")
def optimal_path(paper):
    path, why = timing_path(paper, plan_optimal(paper))
    assert path is not None, why
    return path


@pytest.fixture(scope="module")
def greedy_path(paper):
    path, why = timing_path(paper, plan_greedy(paper))
    assert path is not None, why
    return path


def _spy(monkeypatch):
    """Capture the arguments and result of every law verification."""
    calls = []
    verify = timing._verified_law

    def spy(cache, grid, sd0, v_max, a_max, period):
        law = verify(cache, grid, sd0, v_max, a_max, period)
        calls.append({"grid": grid.copy(), "sd0": np.array(sd0), "law": law})
        return law

    monkeypatch.setattr(timing, "_verified_law", spy)
    return calls


def _reference_duration(problem, path, lower: float, n: int = REFERENCE_GRID) -> float:
    """TOPP-RA on a much finer grid, same limits (and the same cap on ds/dt): the
    constant-acceleration law converges to the time-optimal one as the grid is refined."""
    from hybrid_opt.testing import toppra_reference

    grid = np.linspace(0.0, 1.0, n)
    return toppra_reference(problem, path, grid, timing.S_RATE_CAP / lower)[2]


def _old_style_dense_check(problem, path, grid, sd):
    """The uniform dense check, on a law: 20x the control rate uniformly in
    time, every knot and the instant just before it; evaluated here, independently of the
    library's cache. Returns the largest speed and acceleration ratios."""
    ts, acc = law_module._time_law(grid, sd)
    duration = float(ts[-1])
    n_dense = int(np.ceil(duration * problem.timing.rate_hz * 20)) + 2
    taus = np.unique(
        np.clip(
            np.concatenate([np.linspace(0.0, duration, n_dense), ts, ts - 1e-9 * duration]),
            0.0,
            duration,
        )
    )
    s, sdot, sddot = law_module._eval_law(grid, sd, ts, acc, taus)
    _, dl, ddl = problem.robot.leg_derivatives(*path.derivatives(s))
    v = dl * sdot[:, None]
    a = ddl * (sdot**2)[:, None] + dl * sddot[:, None]
    return float(np.max(np.abs(v) / problem.v_max)), float(np.max(np.abs(a) / problem.a_max))


def _violating_intervals(problem, path, grid, sd, per_interval: int = 24) -> np.ndarray:
    """Grid intervals where the law breaks a limit, found on points spread uniformly in s
    (per_interval per interval, and both knots): bool (N,)."""
    n = len(grid) - 1
    lam = np.linspace(0.0, 1.0, per_interval + 1)
    ds = np.diff(grid)
    s = (grid[:-1, None] + ds[:, None] * lam[None, :]).ravel()
    _, dl, ddl = problem.robot.leg_derivatives(*path.derivatives(s))
    b = sd**2
    k = np.repeat(np.arange(n), len(lam))
    lam_r = np.tile(lam, n)
    bs = (1 - lam_r) * b[k] + lam_r * b[k + 1]
    acc = 0.5 * np.diff(b) / ds
    vr = np.max(np.abs(dl) / problem.v_max, axis=1) * np.sqrt(bs)
    ar = np.max(np.abs(ddl * bs[:, None] + dl * acc[k][:, None]) / problem.a_max, axis=1)
    over = np.maximum(vr, ar).reshape(n, len(lam)) > 1.0 + 1e-10
    return over.any(axis=1)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(int), [0]])))
    return list(zip(edges[::2], edges[1::2], strict=True))


def test_optimal_path_duration_is_near_time_optimal(paper, optimal_path, monkeypatch):
    calls = _spy(monkeypatch)
    prof = time_optimal_profile(paper, optimal_path)
    ref = _reference_duration(paper, optimal_path, prof.duration_lower_bound_s)
    assert ref <= prof.duration_s <= ref * (1 + OPTIMALITY)
    # the correction costs little against TOPP-RA's own law (a uniform stretch: 0.4-1.8 %)
    assert prof.time_correction == "local"
    assert prof.duration_toppra_s == pytest.approx(prof.duration_s / prof.time_stretch)
    assert 1.0 <= prof.time_stretch < 1.0 + 1e-3
    law = calls[-1]["law"]
    assert prof.correction_rounds == law.rounds <= law_module.LOCAL_ROUNDS
    assert prof.corrected_intervals > 0


def test_greedy_correction_is_cheap_and_fine_grid_near_optimal(paper, greedy_path):
    """On the greedy spline TOPP-RA's law itself, on its default grid (801 points), is
    ~1.3 % slower than the time-optimal law (the spline's curvature varies faster than the
    grid resolves): the correction only costs < 0.3 % over TOPP-RA's law there, and on a
    finer TOPP-RA grid the corrected duration is within 0.3 % of the optimum."""
    prof = time_optimal_profile(paper, greedy_path)
    assert prof.time_correction == "local"
    assert 1.0 <= prof.time_stretch < 1.0 + OPTIMALITY
    fine = time_optimal_profile(paper, greedy_path, grid_points=4001)
    ref = _reference_duration(paper, greedy_path, prof.duration_lower_bound_s, 16001)
    assert ref <= fine.duration_s <= ref * (1 + OPTIMALITY)
    assert fine.max_speed_ratio <= 1 + LIMIT_RTOL and fine.max_accel_ratio <= 1 + LIMIT_RTOL


def test_task_segment_correction_is_cheap(monkeypatch):
    """The first segment of the square task (nominal path): TOPP-RA's law is 2 % over the
    limits somewhere between its grid points (the uniform stretch cost 2 %); corrected
    locally it costs < 0.03 %, and on a finer grid the duration is within 0.3 % of the
    optimum (on the default grid, TOPP-RA's law itself is 0.4 % slower than the optimum)."""
    import yaml

    import hybrid_opt as ho
    from conftest import PROBLEMS
    from hybrid_opt.problem._task import task_from_dict

    doc = yaml.safe_load((PROBLEMS / "task_square.yaml").read_text())
    doc["robot"] = str(PROBLEMS / "robots" / "default.yaml")
    seg = task_from_dict(doc, "task_square.yaml").segments[0]
    path, why = timing_path(seg, ho.plan_nominal(seg))
    assert path is not None, why
    calls = _spy(monkeypatch)
    prof = time_optimal_profile(seg, path)
    assert prof.time_correction == "local"
    assert 1.0 <= prof.time_stretch < 1.0 + 3e-4
    vr0, ar0 = _old_style_dense_check(seg, path, calls[-1]["grid"], calls[-1]["sd0"])
    assert max(vr0, ar0) > 1.01
    vr, ar = _old_style_dense_check(seg, path, calls[-1]["grid"], calls[-1]["law"].sd)
    assert vr <= 1 + LIMIT_RTOL and ar <= 1 + LIMIT_RTOL
    fine = time_optimal_profile(seg, path, grid_points=4001)
    ref = _reference_duration(seg, path, prof.duration_lower_bound_s, 16001)
    assert ref <= fine.duration_s <= ref * (1 + OPTIMALITY)


@pytest.mark.parametrize("which", ["optimal", "greedy"])
def test_samples_and_dense_check_within_limits(
    paper, optimal_path, greedy_path, which, monkeypatch
):
    path = optimal_path if which == "optimal" else greedy_path
    calls = _spy(monkeypatch)
    prof = time_optimal_profile(paper, path)
    law, grid = calls[-1]["law"], calls[-1]["grid"]
    tol = 1 + LIMIT_RTOL
    # the control periods, as written
    assert np.all(np.abs(prof.speeds) <= paper.v_max * tol)
    assert np.all(np.abs(prof.accels) <= paper.a_max * tol)
    assert prof.max_speed_ratio <= tol and prof.max_accel_ratio <= tol
    # the samples are the law's, at the control periods
    ts, acc = law_module._time_law(grid, law.sd)
    assert prof.duration_s == pytest.approx(ts[-1], rel=1e-12)
    s, _, _ = law_module._eval_law(grid, law.sd, ts, acc, prof.t)
    np.testing.assert_array_equal(s, prof.u)
    # the dense check as it was (uniform in time), evaluated independently
    vr, ar = _old_style_dense_check(paper, path, grid, law.sd)
    assert vr <= tol and ar <= tol
    # and, on the optimal path, every grid interval densely in s: nowhere over the limits
    # (on the greedy spline, whose l'' has kinks, overshoots of < 0.1 % remain inside a few
    # intervals crossed in ~0.1 ms, between the dense check's points)
    if which == "optimal":
        assert not np.any(_violating_intervals(paper, path, grid, law.sd))
    # TOPP-RA's own law was over the limits (so that this test means something)
    vr0, ar0 = _old_style_dense_check(paper, path, grid, calls[-1]["sd0"])
    assert max(vr0, ar0) > 1 + 1e-3


@pytest.mark.parametrize("which", ["optimal", "greedy"])
def test_correction_touches_only_violations_and_their_repairs(
    paper, optimal_path, greedy_path, which, monkeypatch
):
    """Every interval whose law changed is in a run of changed intervals that contains an
    interval over a limit in TOPP-RA's law; every other interval keeps TOPP-RA's law
    exactly; every interval over a limit was changed."""
    path = optimal_path if which == "optimal" else greedy_path
    calls = _spy(monkeypatch)
    prof = time_optimal_profile(paper, path)
    grid, sd0, sd = calls[-1]["grid"], calls[-1]["sd0"], calls[-1]["law"].sd
    assert np.all(sd <= sd0)
    knot = sd != sd0
    changed = knot[:-1] | knot[1:]
    assert prof.corrected_intervals == int(np.count_nonzero(changed))
    bad = _violating_intervals(paper, path, grid, sd0)
    assert np.any(bad)
    assert np.all(changed[bad])
    for lo, hi in _runs(changed):
        assert np.any(bad[lo:hi]), f"intervals {lo}..{hi - 1} changed without a violation"


def test_a_single_violation_is_corrected_locally(paper, optimal_path, monkeypatch):
    """A law within the limits but for one knot pushed up in the cruise: only that knot's
    neighbourhood changes, bit for bit nothing else."""
    calls = _spy(monkeypatch)
    time_optimal_profile(paper, optimal_path)
    grid, law = calls[-1]["grid"], calls[-1]["law"]
    robot_cache = _LegCache(paper.robot, optimal_path)
    sd_ok = law.sd
    j = len(grid) // 2
    bumped = sd_ok.copy()
    bumped[j] *= 1.01
    again = law_module._verified_law(
        robot_cache, grid, bumped, paper.v_max, paper.a_max, 1 / paper.timing.rate_hz
    )
    assert again.correction == "local"
    changed = np.flatnonzero(again.sd != bumped)
    assert len(changed) and np.all(np.abs(changed - j) <= 3), changed
    assert again.sd[j] < bumped[j]
    assert again.vr <= 1 + LIMIT_RTOL and again.ar <= 1 + LIMIT_RTOL
    # and the first law, already within the limits, is left as it is
    same = law_module._verified_law(
        robot_cache, grid, sd_ok, paper.v_max, paper.a_max, 1 / paper.timing.rate_hz
    )
    assert same.correction == "none" and same.rounds == 0
    np.testing.assert_array_equal(same.sd, sd_ok)


def test_uniform_fallback_when_the_local_loop_does_not_converge(paper, optimal_path, monkeypatch):
    local = time_optimal_profile(paper, optimal_path)
    monkeypatch.setattr(law_module, "LOCAL_ROUNDS", 0)
    prof = time_optimal_profile(paper, optimal_path)
    assert prof.time_correction == "uniform"
    assert prof.max_speed_ratio <= 1 + LIMIT_RTOL and prof.max_accel_ratio <= 1 + LIMIT_RTOL
    # the uniform stretch's cost, which the local correction avoids
    assert prof.time_stretch > 1.0 + 1e-3
    assert prof.duration_s > local.duration_s * (1 + 1e-3)
    summary = prof.summary()
    assert summary["time_correction"] == "uniform"
    assert summary["time_stretch"] == prof.time_stretch


def test_leg_derivatives_evaluated_once_per_point(paper, optimal_path, monkeypatch):
    robot_cls = type(paper.robot)
    original = robot_cls.leg_derivatives
    rows = []

    def counting(self, q, dq, ddq):
        rows.append(len(q))
        return original(self, q, dq, ddq)

    monkeypatch.setattr(robot_cls, "leg_derivatives", counting)
    seen = []
    derivatives = optimal_path.derivatives

    def recording(u, *args):
        seen.append(np.array(u, dtype=float, copy=True).ravel())
        return derivatives(u, *args)

    path = replace(optimal_path, derivatives=recording)
    prof = time_optimal_profile(paper, path)
    s = np.concatenate(seen)
    assert sum(rows) == len(s) == prof.evaluated_points
    assert len(np.unique(s)) == len(s), "a point of the path was evaluated twice"
    # the reference sampling, TOPP-RA's grid, the dense check (20 per control period, a few
    # per interval where the law is fast, the instants next to the knots at a limit) and
    # the control periods: about half of what the dense check evaluated twice did
    grid = timing.default_grid_points(len(path.u))
    dense = 20 * paper.timing.rate_hz * prof.duration_s
    assert len(s) <= 2001 + 5 * grid + 1.2 * dense + len(prof.t)
    twice = 2001 + 3 * grid + 2 * (dense + 2 * grid) + len(prof.t)  # the uniform dense check
    assert len(s) < 0.65 * twice


def test_importing_timing_does_not_import_toppra():
    code = (
        "import sys, numpy as np, hybrid_opt as ho, hybrid_opt.testing\n"
        "import hybrid_opt.timing._time_optimal\n"
        "assert 'toppra' not in sys.modules, 'toppra'\n"
        "assert 'matplotlib.pyplot' not in sys.modules, 'pyplot'\n"
        "from hybrid_opt.planners._nominal import nominal_path\n"
        f"p = ho.load_problem({str(PROBLEMS / 'paper.yaml')!r})\n"
        "legs = hybrid_opt.testing.toppra_path(p, nominal_path(p))\n"
        "from toppra.interpolator import AbstractGeometricPath\n"
        "assert isinstance(legs, AbstractGeometricPath)\n"
        "assert legs(0.5).shape == (10,) and legs(np.array([0.0, 1.0]), 2).shape == (2, 10)\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_summary_keys_are_kept(paper, optimal_path):
    prof = time_optimal_profile(paper, optimal_path)
    keys = set(prof.summary())
    before = {
        "duration_s",
        "duration_naive_s",
        "duration_lower_bound_s",
        "time_stretch",
        "max_speed_ratio",
        "max_accel_ratio",
        "max_leg_error_mm",
        "replay_position_error_mm",
        "replay_angle_error_rad",
        "profile_rows",
        "toppra_time_s",
    }
    assert before <= keys
    assert {"duration_toppra_s", "time_correction", "corrected_intervals"} <= keys


def _fast_greedy_fails():
    problem = ho.load_problem(PROBLEMS / "greedy_fails.yaml")
    path, _ = timing_path(problem, plan_optimal(problem, objective="fast"))
    return problem, path


@pytest.mark.slow
def test_the_local_correction_is_never_slower_than_the_uniform_stretch(monkeypatch):
    """A review found the local correction 2.3 % slower than the uniform stretch it replaced
    (narrow_goal, margin, a_max 50): no knot goes below TOPP-RA's law stretched uniformly."""

    problem = ho.load_problem(PROBLEMS / "narrow_goal.yaml").replace(
        objective="margin", timing={"a_max": 50}
    )
    path, _ = timing_path(problem, plan_optimal(problem))
    local = time_optimal_profile(problem, path)
    monkeypatch.setattr(law_module, "LOCAL_ROUNDS", 0)
    uniform = time_optimal_profile(problem, path)
    assert local.time_correction == "local" and uniform.time_correction == "uniform"
    assert local.duration_s <= uniform.duration_s * (1 + 1e-9)
    assert local.duration_s <= 1.003 * local.duration_toppra_s


@pytest.mark.slow
def test_a_fine_grid_does_not_drive_the_law_to_a_standstill():
    """greedy_fails' fast path at 16,001 grid points: the correction once lowered sdot^2 by
    1e-13 and asked for a 20 GB dense check; now it ends near TOPP-RA's own duration."""
    problem, path = _fast_greedy_fails()
    prof = time_optimal_profile(problem, path, grid_points=16001)
    assert prof.duration_s <= 1.003 * prof.duration_toppra_s
    assert prof.max_speed_ratio <= 1 + LIMIT_RTOL and prof.max_accel_ratio <= 1 + LIMIT_RTOL
