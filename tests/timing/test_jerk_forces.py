"""The jerk stage under force limits (problems/payload.yaml, caps 139.5 N): its NLP bounds
the legs' dynamic forces at its nodes, its verification checks them at every row and on its
dense grid, and its profile carries them. The forces are recomputed here by hand (rigid-body
dynamics with the path's frames finite-differenced, tests/_rigid_body_forces.py) from the
profile's own rows."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from _rigid_body_forces import path_forces

import hybrid_opt as ho
import hybrid_opt.timing._jerk as jerk
from conftest import PROBLEMS
from hybrid_opt.errors import TimingError
from hybrid_opt.planners._optimal import plan_optimal
from hybrid_opt.runs._pipeline import timing_path
from hybrid_opt.timing._forces import dynamic_forces, row_rates
from hybrid_opt.timing._jerk_law import NLP_MARGIN
from hybrid_opt.timing._legs import leg_derivatives3
from hybrid_opt.timing._time_optimal import time_optimal_profile

J_MAX = 1000.0  # mm/s^3


@pytest.fixture(scope="module")
def payload():
    problem = ho.load_problem(PROBLEMS / "payload.yaml").replace(timing={"j_max": J_MAX})
    path, why = timing_path(problem, plan_optimal(problem))
    assert path is not None, why
    return problem, path


def _timed(problem, path, nlp_forces=True):
    """The jerk-limited profile, with what the jerk stage was given and the NLP's law;
    ``nlp_forces=False`` drops the force rows from the NLP (the seed, the dense check and the
    stretch keep them)."""
    seen = {}
    stage, solve = jerk.jerk_limited_profile, jerk.solve_jerk_law

    def spy_stage(*args, **kwargs):
        seen["stage"] = args
        return stage(*args, **kwargs)

    def spy_solve(*args, forces=None, **kwargs):
        seen["forces"], seen["nodes"] = forces, args[9]
        law, info = solve(*args, forces=forces if nlp_forces else None, **kwargs)
        seen["law"] = law
        return law, info

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(jerk, "jerk_limited_profile", spy_stage)
        mp.setattr(jerk, "solve_jerk_law", spy_solve)
        prof = time_optimal_profile(problem, path)
    return prof, seen


@pytest.fixture(scope="module")
def with_rows(payload):
    return _timed(*payload)


@pytest.fixture(scope="module")
def without_rows(payload):
    return _timed(*payload, nlp_forces=False)


@pytest.mark.slow
def test_forces_within_their_caps_at_every_row(payload, with_rows):
    """payload.yaml with a jerk limit is timed (the jerk stage refused it before it bounded
    the forces), and the hand-computed forces at its rows are within the caps."""
    problem, path = payload
    prof, _ = with_rows
    caps = problem.force_limits
    assert prof.jerks is not None and prof.max_jerk_ratio <= 1 + 1e-9
    assert prof.forces is not None and prof.forces.shape == (len(prof.t), 9)
    # u' and u'' at the rows from the profile's own leg speeds and accelerations, then the
    # forces by hand, independently of the library's force code
    sd, sdd = row_rates(problem, path, prof)
    hand = path_forces(problem.robot, problem.load, path.curve, prof.u, sd, sdd, du=1e-4)
    assert np.max(np.abs(hand - prof.forces)) < 1e-3  # N
    assert np.all(np.abs(hand) <= caps + 1e-3)
    assert np.all(np.abs(prof.forces) <= caps * (1 + 1e-9))
    # a force reaches its cap (the forces bind), and the summary says what the rows show
    worst = float(np.max(np.abs(prof.forces) / problem.robot.f_max))
    assert worst > 0.89
    assert worst <= prof.max_dynamic_force_ratio <= 0.9 * (1 + 1e-9)
    assert prof.summary()["force_stretch"] == prof.force_stretch >= 1.0


@pytest.mark.slow
def test_forces_within_their_caps_between_the_rows(payload, with_rows):
    """The NLP's law, stretched as the profile is, on a grid 5x denser than the dense check's
    (100 points per control period): every force within its cap. ``force_stretch`` is what
    the forces of the unstretched law need there."""
    problem, path = payload
    prof, seen = with_rows
    law, k = seen["law"], prof.time_stretch
    taus = np.linspace(0.0, law.duration, int(law.duration * problem.timing.rate_hz * 100))
    s, s1, s2, _ = law(taus)
    f = dynamic_forces(problem, path, s, s1 / k, s2 / k**2)
    assert np.max(np.abs(f) / problem.force_limits) <= 1 + 1e-9
    c = dynamic_forces(problem, path, s, 0 * s, 0 * s)
    f1 = dynamic_forces(problem, path, s, s1, s2)
    caps = problem.force_limits
    d = f1 - c
    need = np.sqrt(np.max(np.where(d > 0, d / (caps - c), -d / (caps + c))))
    assert prof.force_stretch == pytest.approx(max(need, 1.0), rel=1e-4)


@pytest.mark.slow
def test_the_nlp_bounds_the_forces_at_its_nodes(payload, with_rows, without_rows):
    """At the NLP's nodes the dynamic part of every force is within its room (tightened by
    NLP_MARGIN), and the law needs little slowing for its forces; without the force rows the
    NLP's law breaks the caps at its nodes and needs a large uniform slowing: the profile is
    much longer."""
    problem, path = payload
    caps = problem.force_limits
    for prof, seen in (with_rows, without_rows):
        law = seen["law"]
        f = dynamic_forces(problem, path, law.s, law.sd, law.sdd)
        c = seen["forces"][2]
        room = np.where(f > c, caps - c, caps + c)
        share = float(np.max(np.abs(f - c) / room))
        if prof is with_rows[0]:
            assert share <= 1 - NLP_MARGIN + 1e-6, share
        else:
            assert share > 1.5, share
    fast, slow = with_rows[0], without_rows[0]
    assert fast.force_stretch < 1.01 and slow.force_stretch > 1.3
    assert fast.duration_s < 0.8 * slow.duration_s
    for prof in (fast, slow):  # both honour every limit
        assert np.all(np.abs(prof.forces) <= caps * (1 + 1e-9))
        assert prof.max_jerk_ratio <= 1 + 1e-9 and prof.max_accel_ratio <= 1 + 1e-9


@pytest.mark.slow
def test_force_rows_that_never_bind_change_nothing(payload, with_rows):
    """Caps 1000x higher: the NLP's force rows never bind, and the profile is the one of
    the same path timed without force limits (the NLP without force rows)."""
    problem, path = payload
    robot = problem.robot
    loose = dataclasses.replace(problem, robot=dataclasses.replace(robot, f_max=robot.f_max * 1e3))
    free = dataclasses.replace(problem, robot=dataclasses.replace(robot, f_max=None))
    a, seen = _timed(loose, path)
    b, seen_free = _timed(free, path)
    assert seen["forces"] is not None and seen_free["forces"] is None
    assert b.forces is None and "force_stretch" not in b.summary()
    assert a.force_stretch == 1.0
    assert a.duration_s == pytest.approx(b.duration_s, rel=1e-6)
    # and the real caps bind: the same path with them is slower
    assert with_rows[0].duration_s > 1.02 * b.duration_s


@pytest.mark.slow
def test_a_static_force_over_its_cap_at_a_node_is_not_timed(payload, with_rows):
    """The jerk stage given a problem whose caps are stricter than the path's certificate:
    a static force at a node is over its cap, which no time law can help."""
    problem = payload[0]
    _, seen = with_rows
    strict = problem.replace(margins={"force": 0.12})
    with pytest.raises(TimingError, match=r"static force of leg 2 at u = .* over its limit"):
        jerk.jerk_limited_profile(strict, *seen["stage"][1:])


@pytest.mark.slow
def test_the_seed_is_slowed_into_the_force_rows(payload, with_rows):
    """The NLP's seed honours the force rows at its nodes with room to spare, also where
    they are the only limit that binds (the kinematic limits 1e6x looser): IPOPT starts
    inside the feasible set."""
    from hybrid_opt.timing._jerk_seed import _seed

    problem, path = payload
    prof, seen = with_rows
    _, _, _, grid, sd, v_max, a_max, j_max, s_cap = seen["stage"]
    nodes, (fa, fb, fc, caps) = seen["nodes"], seen["forces"]
    d1, d2, d3 = leg_derivatives3(problem.robot, path, nodes)[1:]
    limits = (v_max * 1e6, a_max * 1e6, j_max * 1e6, 1e12, 1e18)

    def share(x, a):
        d = fa * a[:, None] + fb * (x**2)[:, None]
        return float(np.max(np.abs(d) / np.where(d > 0, caps - fc, caps + fc)))

    x, a, _, _ = _seed(grid, sd, nodes, s_cap, (d1, d2, d3), limits)
    assert share(x, a) > 1.1  # TOPP-RA's law smoothed breaks the rows at some node
    x, a, _, T = _seed(grid, sd, nodes, s_cap, (d1, d2, d3), limits, forces=seen["forces"])
    assert share(x, a) == pytest.approx((1 - 2 * NLP_MARGIN) ** 2, rel=1e-9)
    assert np.all(T > 0) and np.sum(T) < 2 * prof.duration_jerk_free_s
