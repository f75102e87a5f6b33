"""The optimal planner: certified on the suite, better than greedy, honest when it fails."""

from __future__ import annotations

import numpy as np
import pytest

import hybrid_opt as ho
from conftest import PROBLEMS
from hybrid_opt.planners.greedy import plan_greedy
from hybrid_opt.planners.optimal import plan_optimal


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
    cert, _ = ho.certify(tight, res.path)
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
