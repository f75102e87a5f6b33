"""Certification proves the condition for every u: a breach between the dense check's points
is caught, clean paths are proven without bisection, and the certificate's lower bounds
never exceed what the path reaches."""

from __future__ import annotations

import numpy as np

import hybrid_opt as ho
from conftest import PROBLEMS
from hybrid_opt.certify._certificate import dense_u


def test_a_dip_between_grid_points_is_rejected(paper):
    """A constant-Delta septic path at 11 samples (a dense grid of 0.01 in u) on a robot whose
    one leg's lower limit lies between that leg's true minimum along the path and its
    smallest value on the grid: every grid point passes, the continuum does not (by about a
    micrometre), and certification says so."""
    import yaml

    problem = paper.replace(samples=11, delta=0.25)
    path = ho.nominal_path(problem)
    robot = problem.robot
    fine = np.linspace(0, 1, 200_001)
    legs = robot.leg_lengths(*path.curve(fine))
    grid = robot.leg_lengths(*path.curve(dense_u(11)))
    best = None
    for leg in range(9):  # the interior minimum that hides deepest between grid points
        k = int(np.argmin(legs[:, leg]))
        if 0 < k < len(fine) - 1:
            hidden = float(grid[:, leg].min() - legs[k, leg])
            if best is None or hidden > best[0]:
                best = (hidden, leg, float(legs[k, leg]), float(grid[:, leg].min()))
    hidden, leg, true_min, grid_min = best
    assert hidden > 2e-4  # mm: the dip below the grid's smallest value
    data = yaml.safe_load((PROBLEMS / "robots" / "default.yaml").read_text())
    lows = [200.0] * 9
    lows[leg] = 0.5 * (true_min + grid_min)
    data["legs"] = {"min": lows, "max": 400.0}
    robot2 = ho.problem.robot_from_dict(data, "dip.yaml")
    dipping = problem.replace(robot=robot2, margins={"stroke": 0.0})
    path2 = ho.nominal_path(dipping)
    cert, chk = ho.certify_path(dipping, path2)
    assert chk.all_ok and not cert.violations  # the dense check alone would certify it
    assert not cert.certified and not cert.summary()["proven"]
    assert "between the dense check's points" in cert.reason()
    assert f"leg {leg + 1} stroke (lower limit)" in cert.reason()
    assert cert.proof.violated  # proven broken at a point, not merely unproven
    assert cert.proof.min_lower_bound["stroke"] <= true_min - lows[leg]


def test_a_clean_path_is_proven_without_bisection():
    problem = ho.load_problem(PROBLEMS / "nominal_ok.yaml")
    cert, _ = ho.certify_path(problem, ho.nominal_path(problem))
    s = cert.summary()
    assert cert.certified and s["proven"] and s["bisections"] == 0
    assert s["intervals"] == (problem.samples - 1) * 10
    assert s["method"] == "interval_mean_value"
    lb = s["min_lower_bound"]
    assert 0 < lb["stroke"] <= cert.min_stroke_margin - problem.margins.stroke
    assert 0 < lb["det_hex_ratio"] <= cert.min_det_hex_ratio - problem.margins.det_hex_ratio
    assert 0 < lb["det_tri_ratio"] <= cert.min_det_tri_ratio - problem.margins.det_tri_ratio
    assert lb["offset"] <= problem.detour.max_offset - cert.max_offset


def test_every_planner_writes_its_certificate(paper_run, planner):
    _, _, summary = paper_run
    s = summary[planner]
    c = s["certificate"]
    assert set(c) >= {"method", "proven", "intervals", "bisections", "time_s", "min_lower_bound"}
    assert c["proven"] is s["certified"]
    assert s["delta_mode"] == "scalar"
    if s["certified"]:
        lb = c["min_lower_bound"]
        assert min(lb["stroke"], lb["det_hex_ratio"], lb["det_tri_ratio"]) >= 0
        # never above what the dense grid saw (the margin's limit subtracted)
        assert lb["stroke"] <= s["min_stroke_margin"] + 1e-12
        assert lb["det_hex_ratio"] <= s["min_det_hex_ratio"] - 0.1 + 1e-12
    else:
        assert c["min_lower_bound"]["stroke"] is None and c["skipped"]


def test_the_greedy_walk_keeps_no_segment_the_proof_rejects():
    """On detour.yaml the dense check passes segments whose leg 1 dips below its limit by
    micrometres between its points; the proof rejects them and the walk resumes there."""
    problem = ho.load_problem(PROBLEMS / "detour.yaml")
    res = ho.plan_greedy(problem)
    assert res.certified and res.info.proof_rejections > 0
    assert res.certificate.proof.proven
    # re-checked at 50x the samples by the plain model: nothing breaks
    u = dense_u(problem.samples, 50)
    legs = problem.robot.leg_lengths(*res.path.curve(u))
    assert np.all(legs >= problem.robot.leg_min) and np.all(legs <= problem.robot.leg_max)


def test_a_narrow_window_at_an_end_is_found():
    """narrow_goal's goal is singularity-free only for a scalar Delta in a window about 0.014
    wide: the proven interval lies in it, and the problem is not called infeasible."""
    from hybrid_opt.planners._endpoints import check_endpoints

    problem = ho.load_problem(PROBLEMS / "narrow_goal.yaml")
    feas = check_endpoints(problem, per_freedom=False)
    assert not feas.proven_infeasible
    (box,) = feas.goal.admissible.admissible
    lo, hi = box[0]
    assert 0.015 < lo < hi < 0.04 and hi - lo > 0.01
    d = np.linspace(lo, hi, 50)
    chk = ho.check_poses(problem, np.repeat(problem.goal[None], len(d), axis=0), d)
    assert chk.ok.all()
    outside = ho.check_poses(
        problem, np.repeat(problem.goal[None], 2, axis=0), [lo - 1e-3, hi + 1e-3]
    )
    assert not outside.ok.any()
