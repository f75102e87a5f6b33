"""Proofs with the force condition: over every u of a path (prove_path's force rows) and over
every Delta of an end pose (delta_admissible_set, check_endpoints).

A proven lower bound of the force margin ``cap - |f|`` (N) must never exceed its minimum on a
dense sample of the path, should be close to it (the gap is reported), and a cap just below the
sampled maximum must make the proof fail on that leg's force. problems/force_infeasible.yaml
needs more than 180 N of leg 1 at its goal for every Delta: proven infeasible by force, in
both scopes, and feasible once f_max is raised above that.

Units: N, mm, rad.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest
import yaml
from hypothesis import event, given, settings
from hypothesis import strategies as st

import hybrid_opt as ho
from conftest import PROBLEMS
from hybrid_opt.certify import dense_u
from hybrid_opt.certify._certificate import prove
from hybrid_opt.certify._delta_set import delta_admissible_set
from hybrid_opt.certify._path_proof import prove_path
from hybrid_opt.paths._enclosure import PathEnclosure
from hybrid_opt.planners._endpoints import scope_of

PAYLOAD = ho.load_problem(PROBLEMS / "payload.yaml")
INFEASIBLE = ho.load_problem(PROBLEMS / "force_infeasible.yaml")
ROBOT, LOAD = PAYLOAD.robot, PAYLOAD.load
CAP = 139.5  # N
DENSE = np.linspace(0.0, 1.0, 20001)


def _limits(problem, **changes) -> dict:
    m = problem.margins
    out = {
        "lo_legs": problem.robot.leg_min + m.stroke,
        "hi_legs": problem.robot.leg_max - m.stroke,
        "eps_hex": m.det_hex_ratio,
        "eps_tri": m.det_tri_ratio,
        "force_caps": problem.force_limits,
        "load": problem.load,
    }
    out.update(changes)
    return out


@pytest.fixture(scope="module")
def optimal():
    res = ho.plan_optimal(PAYLOAD)
    assert res.certified, res.reason
    poses, deltas = res.path.curve(DENSE)
    forces = ROBOT.leg_forces(poses, deltas, LOAD)
    return res, forces


# --- over every u of a path --------------------------------------------------------------------


def test_optimal_path_force_bound_is_proven_never_above_the_dense_minimum(optimal):
    res, forces = optimal
    cert = res.certificate
    lb = cert.summary()["min_lower_bound"]["force"]
    assert cert.proof is not None and cert.proof.proven
    assert lb == cert.proof.min_lower_bound["force"]
    dense_min = float(np.min(CAP - np.abs(forces)))
    k = np.unravel_index(np.argmin(CAP - np.abs(forces)), forces.shape)
    gap = dense_min - lb
    msg = (
        f"force margin: proven lower bound {lb:.6f} N, dense minimum {dense_min:.6f} N (leg "
        f"{k[1] + 1} at u = {DENSE[k[0]]:.5f}), gap {gap:.3g} N"
    )
    print(msg)
    assert lb >= 0.0, msg
    assert lb <= dense_min + 1e-9, msg  # never above the true minimum
    assert gap < 0.05, msg  # and tight


def test_a_cap_just_below_the_sampled_maximum_fails_the_proof_on_that_leg(optimal):
    res, forces = optimal
    peak = np.abs(forces).max(axis=0)
    leg = int(np.argmax(peak / CAP))  # the leg nearest its cap
    edges = dense_u(len(res.path.u))
    enc = res.path.enclosure
    # every other leg far within its cap; this one 0.01 N below its sampled maximum
    caps = peak + 5.0
    caps[leg] = peak[leg] - 0.01
    limits = _limits(PAYLOAD, force_caps=caps, hi_legs=ROBOT.leg_max, lo_legs=ROBOT.leg_min)
    proof = prove_path(ROBOT, enc, edges, max_offset=np.inf, **limits)
    assert not proof.proven
    spots = proof.unproven
    assert spots and all(s.measure == "force" for s in spots), proof.reason()
    assert {s.leg for s in spots} == {leg + 1}, proof.reason()
    assert f"leg {leg + 1} force (N)" in proof.reason()
    assert proof.min_lower_bound["force"] <= -0.01 + 1e-9
    u_peak = DENSE[np.argmax(np.abs(forces[:, leg]))]
    assert any(s.u_lo <= u_peak <= s.u_hi for s in spots), (u_peak, proof.reason())
    for s in spots:
        if s.violated:
            assert s.upper_bound < 0.0
            i = np.argmin(np.abs(DENSE - s.u_violated))
            assert np.abs(forces[i, leg]) > caps[leg] - 1e-3
    # and 0.05 N above it the same path is proven (the bound is that tight)
    caps[leg] = peak[leg] + 0.05
    proof = prove_path(ROBOT, enc, edges, max_offset=np.inf, **dict(limits, force_caps=caps))
    assert proof.proven, proof.reason()
    assert 0.0 <= proof.min_lower_bound["force"] <= 0.05 + 1e-9


def test_nominal_payload_path_is_proven_to_break_the_force_limit():
    path = ho.nominal_path(PAYLOAD)
    proof = prove(PAYLOAD, path, dense_u(len(path.u)))
    assert not proof.proven and proof.violated
    poses, deltas = path.curve(DENSE)
    forces = ROBOT.leg_forces(poses, deltas, LOAD)
    over = np.abs(forces) > CAP
    legs = {int(k) + 1 for k in np.flatnonzero(over.any(axis=0))}
    assert {s.leg for s in proof.unproven if s.measure == "force"} == legs
    assert {s.measure for s in proof.unproven} == {"force"}, proof.reason()
    first = proof.unproven[0]
    assert first.violated and first.upper_bound < 0.0
    k = first.leg - 1
    u_from = DENSE[np.flatnonzero(over[:, k])[0]]
    assert abs(first.u_lo - u_from) < 2e-3, (first.u_lo, u_from)
    dense_min = float(np.min(CAP - np.abs(forces)))
    assert proof.min_lower_bound["force"] <= dense_min + 1e-9
    assert dense_min < -14.0  # about 154 N on a 139.5 N cap


_coord = st.floats(-1.0, 1.0)


@pytest.mark.slow
@settings(max_examples=12, deadline=None)
@given(
    st.lists(_coord, min_size=6, max_size=6),
    st.lists(_coord, min_size=6, max_size=6),
    st.floats(0.0, 1.0),
    st.floats(0.95, 1.1),
    st.lists(st.floats(0.0, 0.1), min_size=9, max_size=9),
)
def test_force_bound_never_above_the_sampled_minimum(start, goal, delta, common, spread):
    """A random nominal path of the loaded robot at a constant Delta, random caps (each leg's
    sampled maximum times ``common`` (0.95..1.1) plus 0..0.1): the proven lower bound of cap -
    |f| is at most its minimum on 5001 points, and a proven path keeps every sampled force
    within its cap."""
    scale = np.array([30.0, 30.0, 30.0, 0.15, 0.15, 0.3])
    p0 = np.array(start) * scale + [0, 0, 20, 0, 0, 0]
    p1 = np.array(goal) * scale + [0, 0, 20, 0, 0, 0]
    u = np.linspace(0.0, 1.0, 5001)
    forces = ROBOT.leg_forces(ho.nominal_poses(p0, p1, u), delta, LOAD)
    caps = np.abs(forces).max(axis=0) * (common + np.array(spread)) + 1e-3
    proof = prove_path(
        ROBOT,
        PathEnclosure(p0, p1, delta),
        np.linspace(0.0, 1.0, 101),
        lo_legs=0.0,
        hi_legs=1e4,
        eps_hex=0.0,
        eps_tri=0.0,
        force_caps=caps,
        load=LOAD,
    )
    margin = caps - np.abs(forces)
    sampled = float(margin.min())
    lb = proof.min_lower_bound["force"]
    assert lb <= sampled + 1e-9 * (1 + caps.max()), (lb, sampled)
    event("proven" if proof.proven else "not proven")
    if proof.proven:
        assert lb >= 0.0
        assert np.all(np.abs(forces) <= caps), sampled
    if sampled < 0:
        assert not proof.proven
        leg = int(np.unravel_index(np.argmin(margin), margin.shape)[1]) + 1
        assert any(s.measure == "force" and s.leg == leg for s in proof.unproven)


# --- over every Delta of an end pose ----------------------------------------------------------


def _goal_forces(problem, per_freedom: bool) -> tuple[float, int]:
    """The smallest, over a grid of Deltas, of the largest |f| (N) at the goal, and the leg
    (1..9) that carries it there."""
    if per_freedom:
        g = np.linspace(0.0, 1.0, 21)
        deltas = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    else:
        deltas = np.repeat(np.linspace(0.0, 1.0, 2001)[:, None], 3, axis=1)
    f = problem.robot.leg_forces(np.tile(problem.goal, (len(deltas), 1)), deltas, problem.load)
    f = np.abs(f)
    i = int(np.argmin(f.max(axis=1)))
    return float(f[i].max()), int(np.argmax(f[i])) + 1


@pytest.mark.parametrize("per_freedom", [False, True], ids=["scalar", "per_freedom"])
def test_force_infeasible_goal_is_proven_for_every_delta(per_freedom):
    best, leg = _goal_forces(INFEASIBLE, per_freedom)
    assert best > CAP + 30.0  # about 182 N: a sampled check agrees it cannot be met
    feas = ho.check_endpoints(INFEASIBLE, per_freedom=per_freedom)
    assert feas.proven_infeasible, feas.reason
    scope = scope_of(INFEASIBLE, per_freedom)
    assert f"the goal breaks the singularity-free condition for every {scope}" in feas.reason
    assert f"leg {leg} force above its limit on 100.0 %" in feas.reason, feas.reason
    goal = feas.goal.admissible
    assert goal.proven_empty and goal.per_freedom is per_freedom
    assert goal.excluded_by and {m for m, _ in goal.excluded_by} == {"force"}
    assert goal.measure("inadmissible") == pytest.approx(1.0, rel=1e-12)
    assert feas.start.feasible  # the start is fine: only the goal's forces exclude it


def _write_problem(tmp_path, f_max: float):
    """force_infeasible.yaml (its payload too) on a copy of loaded.yaml with another f_max,
    both written to ``tmp_path``."""
    robot = yaml.safe_load((PROBLEMS / "robots" / "loaded.yaml").read_text())
    robot["actuators"]["f_max"] = f_max
    (tmp_path / "robot.yaml").write_text(yaml.safe_dump(robot))
    spec = yaml.safe_load((PROBLEMS / "force_infeasible.yaml").read_text())
    spec = copy.deepcopy(spec)
    spec["robot"] = "robot.yaml"
    file = tmp_path / f"raised_{f_max:g}.yaml"
    file.write_text(yaml.safe_dump(spec))
    return ho.load_problem(file)


@pytest.mark.parametrize("per_freedom", [False, True], ids=["scalar", "per_freedom"])
def test_raising_f_max_above_the_goal_forces_makes_it_feasible(tmp_path, per_freedom):
    best, _ = _goal_forces(INFEASIBLE, per_freedom=False)
    # caps (90 % of f_max) 1 N above and 1 N below the least force the goal needs
    above = _write_problem(tmp_path, (best + 1.0) / 0.9)
    below = _write_problem(tmp_path, (best - 1.0) / 0.9)
    assert above.force_limits[0] == pytest.approx(best + 1.0)
    feas = ho.check_endpoints(above, per_freedom=per_freedom)
    assert not feas.proven_infeasible, feas.reason
    assert feas.goal.feasible and feas.start.feasible
    adm = feas.goal.admissible.admissible
    # the goal's least force is at Delta = 1 (the hexapod's full share): admissible there
    ones = np.ones(adm.shape[1])
    assert np.any(np.all((adm[..., 0] <= ones) & (ones <= adm[..., 1]), axis=1)), adm
    assert ho.check_endpoints(below, per_freedom=per_freedom).proven_infeasible
    if not per_freedom:  # the planners no longer refuse it
        res = ho.plan_nominal(above)
        assert res.status != ho.Status.INFEASIBLE, res.reason
        assert ho.plan_nominal(below).status == ho.Status.INFEASIBLE


def test_delta_set_at_the_goal_is_tight_to_the_force_needed():
    """0.05 N below the least force the goal needs (over every scalar Delta) the set is proven
    empty; 0.05 N above, the Deltas near the best one are proven admissible."""
    best, leg = _goal_forces(INFEASIBLE, per_freedom=False)
    limits = _limits(INFEASIBLE)
    for cap, feasible in ((best - 0.05, False), (best + 0.05, True)):
        dset = delta_admissible_set(
            ROBOT, INFEASIBLE.goal, **dict(limits, force_caps=np.full(9, cap))
        )
        assert dset.feasible is feasible, (cap, dset.reason())
        if feasible:
            assert dset.admissible[-1, 0, 1] == 1.0
            d = np.linspace(dset.admissible[-1, 0, 0], 1.0, 50)
            f = ROBOT.leg_forces(np.tile(INFEASIBLE.goal, (50, 1)), d, INFEASIBLE.load)
            assert np.all(np.abs(f) <= cap)  # every Delta proven admissible is
        else:
            assert dset.proven_empty
            assert set(dset.excluded_by) == {("force", leg)}
    # without the force condition the goal is admissible for every Delta
    plain = delta_admissible_set(ROBOT, INFEASIBLE.goal, **dict(limits, force_caps=None))
    assert plain.measure("admissible") == pytest.approx(1.0)
