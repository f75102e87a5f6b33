"""The optimal planner: certified on the suite, better than greedy, honest when it fails."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import hybrid_opt as ho
from conftest import PROBLEMS
from hybrid_opt.planners._greedy import plan_greedy
from hybrid_opt.planners._optimal import plan_optimal


def _with_options(problem, **opts):
    return problem.replace(optimal=opts)


def test_paper_optimal_beats_greedy(paper, paper_run):
    opt = paper_run[0].results["optimal"]
    grd = paper_run[0].results["greedy"]
    assert opt.certified and grd.certified
    mo, mg = opt.metrics(paper).to_dict(), grd.metrics(paper).to_dict()
    assert mo["max_delta_step"] < 0.25 * mg["max_delta_step"]
    assert mo["min_stroke_margin"] >= mg["min_stroke_margin"]
    assert mo["worst"]["normalised_margin"] >= mg["worst"]["normalised_margin"]
    assert max(mo["max_leg_step"]) < max(mg["max_leg_step"])


def test_detour_case_optimal_detours_smoothly():
    problem = ho.load_problem(PROBLEMS / "detour.yaml")
    res = plan_optimal(problem)
    assert res.certified
    m = res.metrics(problem).to_dict()
    assert 0.5 < m["max_offset"] <= problem.detour.max_offset  # it must leave the nominal path
    greedy = plan_greedy(problem).metrics(problem).to_dict()
    assert m["max_delta_step"] < greedy["max_delta_step"]
    assert max(m["max_leg_step"]) < max(greedy["max_leg_step"])


def test_certification_rounds_add_points():
    """With few samples the first solution breaks between them; added points repair it."""
    problem = ho.load_problem(PROBLEMS / "detour.yaml").replace(samples=11)
    res = plan_optimal(problem)
    assert res.certified
    rounds = res.info.rounds
    assert len(rounds) > 1 and not rounds[0].certified and rounds[-1].certified
    assert res.info.constraint_points > 11
    assert len(res.path.u) == 11  # the path is still reported at the planning samples


@pytest.mark.slow
def test_failure_reports_ipopt_and_where():
    problem = ho.load_problem(PROBLEMS / "detour.yaml").replace(
        detour={"max_offset": 0.5}, optimal={"delta_per_freedom": False}
    )
    res = plan_optimal(problem)
    assert res.status == "failed" and not res.certified
    # IPOPT's own status text is reported, not pinned here (casadi is not pinned)
    assert res.reason.startswith(f"IPOPT {res.info.ipopt_status} after ")
    assert not any(r.certified for r in res.info.rounds)
    assert "leg 1 below its stroke limit" in res.reason and "u in [0.4" in res.reason
    m = res.metrics(problem).to_dict()
    assert m["ipopt_status"] == res.info.ipopt_status and m["iterations"] > 0


@pytest.mark.slow
def test_objectives_do_what_they_say(paper, paper_run):
    smooth = paper_run[0].results["optimal"]
    margin = plan_optimal(paper, objective="margin")
    fast = paper_run[0].results["optimal_fast"]
    for r in (smooth, margin, fast):
        assert r.certified, r.reason
    ms, mm = smooth.metrics(paper).to_dict(), margin.metrics(paper).to_dict()
    assert mm["worst"]["normalised_margin"] > ms["worst"]["normalised_margin"] + 0.01
    assert mm["min_stroke_margin"] > ms["min_stroke_margin"] + 1.0

    def speed_bound(res):  # integral of max_i |dl_i/du| / v_i, by differences on a fine grid
        u = np.linspace(0, 1, 4001)
        legs = paper.robot.leg_lengths(*res.path.curve(u))
        rate = np.abs(np.diff(legs, axis=0)) / np.diff(u)[:, None] / paper.v_max
        return float(np.sum(rate.max(axis=1) * np.diff(u)))

    assert speed_bound(fast) < 0.98 * speed_bound(smooth)


def test_per_freedom_delta(paper):
    res = plan_optimal(_with_options(paper, delta_per_freedom=True))
    assert res.certified
    d = res.path.deltas
    assert not np.allclose(d[:, 0], d[:, 1]) or not np.allclose(d[:, 1], d[:, 2])
    lo, hi = paper.delta_bounds
    assert np.all((d >= lo) & (d <= hi))


def test_greedy_seed_and_nlp_reuse(paper):
    seeded = plan_optimal(_with_options(paper, seed="greedy"))
    assert seeded.certified and seeded.info.seed == "greedy"
    again = plan_optimal(paper)
    again2 = plan_optimal(paper)
    assert again2.info.rounds[0].build_time_s == 0.0  # built once, reused
    np.testing.assert_allclose(again.path.deltas, again2.path.deltas, atol=1e-12)


@pytest.mark.slow
def test_narrow_goal_needs_a_per_freedom_delta():
    """Scalar Delta: IPOPT finds the problem locally infeasible, from both seeds, and says
    where; the per-freedom Delta the problem file asks for certifies."""
    problem = ho.load_problem(PROBLEMS / "narrow_goal.yaml")
    assert problem.optimal.delta_per_freedom
    scalar = plan_optimal(_with_options(problem, delta_per_freedom=False))
    assert scalar.status == "failed"
    assert scalar.info.seeds_tried == ["nominal", "greedy"]
    assert scalar.reason.endswith("set optimal.delta_per_freedom: auto")
    assert scalar.reason.startswith("IPOPT ") and "(worst at u = 1.000)" in scalar.reason
    per_freedom = plan_optimal(problem)
    assert per_freedom.certified
    d = per_freedom.path.deltas
    # a constant per-freedom Delta does it (z 0.57, alpha 0.15, beta 0.06 here)
    assert np.max(np.abs(d[:, 0] - d[:, 1])) > 0.05 or np.max(np.abs(d[:, 1] - d[:, 2])) > 0.05


def test_certification_checks_the_offset_bound():
    """certify knows detour.max_offset: the detour path, re-checked against a tighter bound
    than it was planned for, is not certified, and the reason says offset and where."""
    problem = ho.load_problem(PROBLEMS / "detour.yaml")
    res = plan_optimal(problem)
    assert res.certified
    tight = problem.replace(detour={"max_offset": 1.0})
    cert, _ = ho.certify_path(tight, res.path)
    assert not cert.certified
    assert "offset from the nominal path above detour.max_offset" in cert.reason()
    assert all(v.measure == "offset" for v in cert.violations)


def test_unknown_objective_is_an_input_error(paper):
    with pytest.raises(ho.InputError, match="objective: must be one of smooth, margin, fast"):
        plan_optimal(paper, objective="fats")


def test_auto_mode_rescues_a_scalar_failure_with_a_per_freedom_delta():
    """With the default delta_per_freedom: auto, the detour problem with a 0.5 mm offset
    bound (the scalar NLP fails: see above) certifies with a per-freedom Delta, and says
    what the scalar attempt gave."""
    problem = ho.load_problem(PROBLEMS / "detour.yaml").replace(detour={"max_offset": 0.5})
    assert problem.optimal.delta_per_freedom == "auto"
    res = plan_optimal(problem)
    assert res.certified, res.reason
    assert res.metrics(problem).delta_mode == "per_freedom"
    assert res.info.scalar_attempt.startswith("scalar Delta: failed: IPOPT ")
    assert res.metrics(problem).certificate["proven"] is True


# --- speed: a subset of the samples first, warm-started rounds --------------------------


def test_smooth_starts_from_a_subset_and_adds_samples_where_it_breaks():
    """detour.yaml: 26 of 101 samples, then the samples around what broke; the path is
    certified whatever points the NLP had (the proof covers every u)."""
    from hybrid_opt.paths import sample_u
    from hybrid_opt.planners import _optimal as opt_mod

    problem = ho.load_problem(PROBLEMS / "detour.yaml")
    res = plan_optimal(problem)
    rounds = res.info.rounds
    assert res.certified and rounds[0].points == 26 and len(rounds) >= 2
    assert 26 < rounds[-1].points < problem.samples  # added where needed, not everything
    first = opt_mod._initial_points(problem, "smooth")
    np.testing.assert_array_equal(first, sample_u(101)[::4])
    # margin and fast measure their objective at the points: every sample from the start
    assert len(opt_mod._initial_points(problem, "fast")) == 101
    assert len(opt_mod._initial_points(problem, "margin")) == 101


def test_the_last_round_has_every_sample(monkeypatch):
    problem = ho.load_problem(PROBLEMS / "detour.yaml").replace(optimal={"max_rounds": 2})
    res = plan_optimal(problem)
    assert res.info.rounds[-1].points >= problem.samples


def test_later_rounds_are_warm_started_and_need_fewer_iterations(monkeypatch):
    from hybrid_opt.planners import _optimal as opt_mod

    problem = ho.load_problem(PROBLEMS / "detour.yaml")
    warm = plan_optimal(problem).info.rounds
    monkeypatch.setattr(opt_mod, "WARM_ROUNDS", False)
    cold = plan_optimal(problem).info.rounds
    assert [r.warm for r in warm] == [False] + [True] * (len(warm) - 1)
    assert not any(r.warm for r in cold)
    assert [r.points for r in warm[:2]] == [r.points for r in cold[:2]]
    assert warm[1].iterations < cold[1].iterations  # the same second NLP, started warm


def test_a_warm_start_carries_each_point_to_the_same_point(paper):
    """The primal and dual values of a solve on 11 points, carried to an NLP on 13 (two
    added): every per-point column lands on its own point, the added ones get the seed's
    primal values and zero multipliers, the spline blocks are copied whole."""
    from hybrid_opt.paths import sample_u
    from hybrid_opt.planners import _optimal_nlp as on

    fp = on.robot_fingerprint(paper.robot)
    opt = paper.optimal

    def nlp(points, objective="fast", warm=False):
        st = on.Structure(
            fp,
            tuple(points),
            opt.delta_control_points,
            opt.offset_control_points,
            False,
            objective,
            100,
            warm=warm,
        )
        return on.OptimalNLP(paper.robot, st)

    u11 = sample_u(11)
    u13 = np.union1d(u11, [0.05, 0.55])
    small = nlp(u11)
    seed = on.Seed(
        np.full((opt.delta_control_points, 1), 0.3), np.zeros((opt.offset_control_points, 3))
    )
    run = small.solve(paper, seed)
    big = nlp(u13, warm=True)  # fast: its per-point epigraph T is carried too
    cols = np.searchsorted(u13, u11)
    d = big.declaration
    lam_g = d.unpack(d.carry("constraints", run.lam_g, cols, lambda b: 0.0), "constraints")
    for name, value in lam_g.items():
        np.testing.assert_array_equal(value[:, cols], run.lam_g[name])
        added = np.setdiff1d(np.arange(13), cols)
        assert not np.any(value[:, added])
    x = d.unpack(d.carry("variables", run.values, cols, lambda b: -1.0))
    np.testing.assert_array_equal(x["c_off"], run.values["c_off"])
    np.testing.assert_array_equal(x["T"][:, cols], run.values["T"])
    assert np.all(x["T"][:, [1, 7]] == -1.0)  # u = 0.05 and 0.55: from the fill
    # IPOPT from the carried point: fewer iterations than from the splines alone (margin;
    # the fast objective's rounds are not warm-started, it was slower)
    small, big = nlp(u11, "margin"), nlp(u13, "margin", warm=True)
    run = small.solve(paper, seed)
    warm = big.solve(paper, run.seed, run)
    cold = big.solve(paper, run.seed)
    assert warm.success and cold.success and warm.iterations < cold.iterations


def test_one_round_only_solves_on_every_sample():
    """max_rounds: 1 leaves no round to add samples in: the one NLP has all of them (a
    review found detour.yaml not certified on 26 points when it had been on 101)."""
    problem = ho.load_problem(PROBLEMS / "detour.yaml").replace(
        optimal={"max_rounds": 1, "delta_per_freedom": False}
    )
    res = plan_optimal(problem)
    assert [r.points for r in res.info.rounds] == [101]
    assert res.certified


def test_a_cold_retry_after_a_failed_warm_start_is_reported_cold(monkeypatch):
    from hybrid_opt.planners import _optimal_nlp as on

    real = on.OptimalNLP.solve

    def warm_fails(self, problem, seed, warm=None):
        run = real(self, problem, seed, warm)
        if warm is not None:
            return dataclasses.replace(run, success=False, status="Forced_Failure")
        return run

    monkeypatch.setattr(on.OptimalNLP, "solve", warm_fails)
    res = plan_optimal(ho.load_problem(PROBLEMS / "detour.yaml"))
    rounds = res.info.rounds
    assert res.certified
    failed = [k for k, r in enumerate(rounds) if r.ipopt_status == "Forced_Failure"]
    assert failed and all(rounds[k].warm and not rounds[k + 1].warm for k in failed)
