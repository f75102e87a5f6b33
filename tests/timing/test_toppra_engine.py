"""``timing.engine: toppra`` (:mod:`hybrid_opt.timing._toppra_engine`): toppra's own TOPPRA
times the same paths as the native numpy TOPP-RA, under speed and acceleration limits
(paper, detour) and force limits (payload), with the same durations; the option is read,
refused when wrong and when toppra is missing, and toppra's failures are TimingErrors."""

from __future__ import annotations

import sys

import numpy as np
import pytest
import yaml

import hybrid_opt as ho
from conftest import PROBLEMS
from hybrid_opt.errors import InputError, ProblemFileError, TimingError
from hybrid_opt.planners._optimal import plan_optimal
from hybrid_opt.runs._pipeline import timing_path
from hybrid_opt.timing._law import _time_law
from hybrid_opt.timing._time_optimal import _force_rows, time_optimal_profile
from hybrid_opt.timing._topp import ToppCode, topp_ra
from hybrid_opt.timing._toppra_engine import toppra_topp
from hybrid_opt.timing._verify import LIMIT_RTOL

#: (problem file, planner objective) of each compared path
CASES = [
    ("paper", "smooth"),
    ("detour", "smooth"),
    ("payload", "smooth"),
    ("payload", "fast"),
]


def _legs_of(problem, path):
    return lambda s: problem.robot.leg_derivatives(*path.derivatives(s))


@pytest.fixture(scope="module", params=CASES, ids=[f"{n}-{o}" for n, o in CASES])
def both(request):
    """A suite problem's optimal path timed by each engine: (problem, native, toppra)."""
    name, objective = request.param
    problem = ho.load_problem(PROBLEMS / f"{name}.yaml")
    path, why = timing_path(problem, plan_optimal(problem, objective=objective))
    assert path is not None, why
    native = time_optimal_profile(problem, path)
    toppra = time_optimal_profile(problem.replace(timing={"engine": "toppra"}), path)
    return problem, native, toppra


def test_both_engines_give_the_same_durations(both):
    _, native, toppra = both
    assert (native.engine, toppra.engine) == ("native", "toppra")
    # toppra's law is the same on the grid up to its safety factor (each forward step 0.01 %
    # of (ds/dt)^2 below the largest): never faster, 1e-7 slower on these paths
    assert native.duration_toppra_s < toppra.duration_toppra_s
    assert toppra.duration_toppra_s < native.duration_toppra_s * (1 + 1e-6)
    # the correction of the law between grid points may lower other knots: within 0.05 %
    assert toppra.duration_s == pytest.approx(native.duration_s, rel=1e-3)


def test_both_profiles_pass_the_verification(both):
    problem, native, toppra = both
    for prof in (native, toppra):
        assert prof.max_speed_ratio <= 1 + LIMIT_RTOL
        assert prof.max_accel_ratio <= 1 + LIMIT_RTOL
        assert max(prof.max_speed_ratio, prof.max_accel_ratio) > 0.999  # a limit binds
        assert prof.max_leg_error <= 1e-9
        assert prof.replay_position_error < 1e-6 and prof.replay_angle_error < 1e-8
        assert prof.u[0] == 0.0 and prof.u[-1] == pytest.approx(1.0, abs=1e-12)
        np.testing.assert_allclose(prof.speeds[[0, -1]], 0.0, atol=1e-9)
    if problem.force_limits is None:
        assert native.forces is None and toppra.forces is None
        return
    reserve = 1 - problem.margins.force  # the caps, as a fraction of f_max
    for prof in (native, toppra):
        assert prof.max_dynamic_force_ratio <= reserve * (1 + LIMIT_RTOL)
        assert prof.force_stretch >= 1.0
        assert prof.forces.shape == prof.legs.shape
    assert toppra.max_dynamic_force_ratio == pytest.approx(native.max_dynamic_force_ratio, rel=1e-3)


def test_the_engine_is_in_the_summary_only_when_it_is_toppra(both):
    _, native, toppra = both
    assert "timing_engine" not in native.summary()
    assert toppra.summary()["timing_engine"] == "toppra"
    assert set(toppra.summary()) - set(native.summary()) == {"timing_engine"}


@pytest.fixture(scope="module")
def payload_grid():
    """payload.yaml's optimal path, a 301-point grid, its leg derivatives and force rows."""
    problem = ho.load_problem(PROBLEMS / "payload.yaml")
    path, why = timing_path(problem, plan_optimal(problem))
    assert path is not None, why
    grid = np.linspace(0.0, 1.0, 301)
    _, dl, ddl = problem.robot.leg_derivatives(*path.derivatives(grid))
    return problem, path, grid, dl, ddl, _force_rows(problem, path, grid)


def test_toppra_holds_the_force_rows_at_both_ends_of_each_interval(payload_grid):
    """SecondOrderConstraint with the interpolation discretisation: at every grid point,
    with each interval's constant d2s/dt2, the forces within their caps at both of its
    ends; the forces bind; the controllable sets are the native engine's."""
    problem, path, grid, dl, ddl, rows = payload_grid
    a, b, c, cap = rows
    res = toppra_topp(
        _legs_of(problem, path), grid, dl, ddl, problem.v_max, problem.a_max, 50.0, rows
    )
    assert res.ok, res.code
    x = res.sd**2
    u = np.diff(x) / (2 * np.diff(grid))
    at_start = a[:-1] * u[:, None] + b[:-1] * x[:-1, None] + c[:-1]
    at_end = a[1:] * u[:, None] + b[1:] * x[1:, None] + c[1:]
    worst = max(np.max(np.abs(at_start) / cap), np.max(np.abs(at_end) / cap))
    assert 0.999 < worst <= 1 + 1e-9
    native = topp_ra(grid, dl, ddl, problem.v_max, problem.a_max, 50.0, rows)
    scale = np.maximum(1.0, np.abs(native.controllable))
    assert np.max(np.abs(res.controllable - native.controllable) / scale) < 1e-6
    # without the rows toppra is over 1 % faster: the SecondOrderConstraint is not idle
    plain = toppra_topp(_legs_of(problem, path), grid, dl, ddl, problem.v_max, problem.a_max, 50.0)
    slower, faster = (_time_law(grid, r.sd)[0][-1] for r in (res, plain))
    assert slower > faster * 1.01


def test_toppra_is_called_only_when_chosen(payload_grid, monkeypatch):
    import toppra.algorithm as algo

    problem, path, *_ = payload_grid
    calls = []
    original = algo.TOPPRA.compute_parameterization

    def counting(self, *args, **kwargs):
        calls.append(len(self.gridpoints))
        return original(self, *args, **kwargs)

    monkeypatch.setattr(algo.TOPPRA, "compute_parameterization", counting)
    native = time_optimal_profile(problem, path)
    assert calls == [] and native.engine == "native"
    toppra = time_optimal_profile(problem.replace(timing={"engine": "toppra"}), path)
    assert calls == [801] and toppra.engine == "toppra"  # one run, at the first ds/dt cap


def test_a_toppra_failure_is_a_timing_error(payload_grid, monkeypatch):
    """toppra's forward pass failing (its ErrUnknown) at every ds/dt cap is the native
    engine's FORWARD_FAILED: a TimingError that says so."""
    import toppra.algorithm as algo

    problem, path, *_ = payload_grid
    original = algo.TOPPRA.compute_parameterization

    def failing(self, *args, **kwargs):
        out = original(self, *args, **kwargs)
        self.problem_data.return_code = algo.ParameterizationReturnCode.ErrUnknown
        return out

    monkeypatch.setattr(algo.TOPPRA, "compute_parameterization", failing)
    with pytest.raises(TimingError, match="forward pass left the controllable sets"):
        time_optimal_profile(problem.replace(timing={"engine": "toppra"}), path)
    assert time_optimal_profile(problem, path).duration_s > 0  # the native engine unaffected


def test_an_uncontrollable_path_is_uncontrollable_at_its_stage():
    """A force row at grid point 30 that needs ``(ds/dt)^2 >= 1`` there (``|2 - x| <= 1``)
    where the legs' speed limits allow 0.09 at most: toppra's FailUncontrollable, at that
    stage, with the sets controllable after it. (A row over its cap at rest, ``|C| > F``:
    what the timing stage refuses before either engine runs.)"""
    grid = np.linspace(0.0, 1.0, 51)
    line = np.linspace(10.0, 100.0, 9)

    def legs_of(s):
        s = np.asarray(s, dtype=float)[:, None]
        return 200.0 + s * line, np.ones_like(s) * line, np.zeros_like(s) * line

    _, dl, ddl = legs_of(grid)
    a, b, c = np.zeros((51, 9)), np.zeros((51, 9)), np.zeros((51, 9))
    b[30, 4], c[30, 4] = -1.0, 2.0
    ones = np.ones(9)
    res = toppra_topp(legs_of, grid, dl, ddl, 30 * ones, 100 * ones, 50.0, (a, b, c, ones))
    assert res.code is ToppCode.UNCONTROLLABLE and not res.ok and res.sd is None
    assert res.stage == 30
    assert np.all(np.isfinite(res.controllable[31:])) and np.isnan(res.controllable[30]).all()
    assert res.controllable[31, 1] == pytest.approx(0.09)  # (30 / 100 mm/s)^2
    free = toppra_topp(legs_of, grid, dl, ddl, 30 * ones, 100 * ones, 50.0, (a, b, 0 * c, ones))
    assert free.ok and np.max(free.sd) == pytest.approx(0.3, rel=1e-3)  # 30 / 100 mm/s


def test_inputs_the_native_engine_refuses_are_refused_alike():
    grid = np.linspace(0.0, 1.0, 11)
    dl, ddl = np.ones((11, 9)), np.zeros((11, 9))
    dl[7, 3] = np.nan

    def legs_of(s):
        raise AssertionError("toppra ran on refused inputs")

    for args in (
        (dl, ddl, np.ones(9), np.ones(9), 5.0),
        (np.ones((11, 9)), ddl, -np.ones(9), np.ones(9), 5.0),
        (np.zeros((11, 9)), ddl, np.ones(9), np.ones(9), np.inf),
    ):
        theirs = toppra_topp(legs_of, grid, *args)
        mine = topp_ra(grid, *args)
        assert (theirs.code, theirs.stage) == (mine.code, mine.stage)
        assert theirs.code is not ToppCode.OK


# --- the problem field ---------------------------------------------------------------------


def _paper_spec(tmp_path, **timing):
    spec = yaml.safe_load((PROBLEMS / "paper.yaml").read_text())
    spec["robot"] = str(PROBLEMS / "robots" / "default.yaml")
    spec["timing"] = {**spec["timing"], **timing}
    f = tmp_path / "engine.yaml"
    f.write_text(yaml.safe_dump(spec))
    return f


def test_a_problem_file_chooses_the_engine(tmp_path, paper):
    problem = ho.load_problem(_paper_spec(tmp_path, engine="toppra"))
    assert problem.timing.engine == "toppra" and problem.timing.rate_hz == 100
    assert paper.timing.engine == "native"  # absent: the native engine


@pytest.mark.parametrize("value", ["fast", "TOPPRA", 1, None])
def test_a_bad_engine_is_refused_on_one_line_naming_the_field(tmp_path, value):
    f = _paper_spec(tmp_path, engine=value)
    with pytest.raises(ProblemFileError) as err:
        ho.load_problem(f)
    assert err.value.field == "timing.engine"
    assert "\n" not in str(err.value) and "'native' or 'toppra'" in str(err.value)


def _without_toppra(monkeypatch):
    for name in [m for m in sys.modules if m == "toppra" or m.startswith("toppra.")]:
        monkeypatch.setitem(sys.modules, name, None)
    monkeypatch.setitem(sys.modules, "toppra", None)


def test_without_toppra_the_file_is_refused_naming_the_extra(tmp_path, monkeypatch):
    f = _paper_spec(tmp_path, engine="toppra")
    _without_toppra(monkeypatch)
    with pytest.raises(ProblemFileError) as err:
        ho.load_problem(f)
    assert err.value.field == "timing.engine" and "hybrid_opt[toppra]" in str(err.value)
    assert ho.load_problem(_paper_spec(tmp_path)).timing.engine == "native"


def test_without_toppra_timing_with_it_is_an_input_error(payload_grid, monkeypatch):
    """A problem validated where toppra was installed, timed where it is not."""
    problem, path, *_ = payload_grid
    chosen = problem.replace(timing={"engine": "toppra"})
    _without_toppra(monkeypatch)
    with pytest.raises(InputError, match=r"^timing\.engine: toppra is not installed") as err:
        time_optimal_profile(chosen, path)
    assert "hybrid_opt[toppra]" in str(err.value) and "\n" not in str(err.value)
    assert time_optimal_profile(problem, path).engine == "native"
