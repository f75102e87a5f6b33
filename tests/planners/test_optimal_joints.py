"""The optimal planner keeps the joints within their tilt limits and the legs apart (its rows
``cos(theta_k) >= cos(max_angle_k)`` and ``distance_p >= diameter + margins.clearance`` for
the joints and pairs near their limits), where its path without those rows does not.

Two problems, each the suite's with the default robot given a limit (units deg, mm):

- ``nominal_ok.yaml`` with ``joints: {max_angle_deg: 12.4}``: at the nominal Delta = 0.5
  joint 7 (hexapod platform 1) reaches 12.56 deg near the goal; a Delta of 0.3 keeps every
  joint within 12.24 deg.
- ``paper.yaml`` with ``legs.diameter: 51.2``: the optimal path without the rows (a constant
  Delta of 0.35) brings legs 3-4 to 51.15 mm; Delta 0.37-0.38 at the goal keeps 51.2 within
  the stroke limits.

Angles and distances are recomputed here with Robot.joint_angles and
Robot.leg_pair_distances on 20001 points of the path.
"""

from __future__ import annotations

import numpy as np
import pytest
import yaml

import hybrid_opt as ho
import hybrid_opt.planners._optimal as optimal_module
from conftest import PROBLEMS
from hybrid_opt.paths import nominal_of

MAX_ANGLE_DEG = 12.4
DIAMETER = 51.2
DENSE = np.linspace(0.0, 1.0, 20001)


def _problem(folder, base: str, robot_changes: dict, **problem_changes) -> ho.Problem:
    """The suite's ``base`` problem with the default robot changed (a copy in ``folder``)."""
    (folder / "robots").mkdir(parents=True, exist_ok=True)
    robot = yaml.safe_load((PROBLEMS / "robots" / "default.yaml").read_text())
    for section, values in robot_changes.items():
        robot[section] = {**robot.get(section, {}), **values}
    (folder / "robots" / "default.yaml").write_text(yaml.safe_dump(robot))
    problem = yaml.safe_load((PROBLEMS / base).read_text())
    problem.update(problem_changes)
    (folder / base).write_text(yaml.safe_dump(problem))
    return ho.load_problem(folder / base)


@pytest.fixture(scope="module")
def joint_problem(tmp_path_factory):
    folder = tmp_path_factory.mktemp("joints")
    return _problem(folder, "nominal_ok.yaml", {"joints": {"max_angle_deg": MAX_ANGLE_DEG}})


@pytest.fixture(scope="module")
def clearance_problem(tmp_path_factory):
    folder = tmp_path_factory.mktemp("clearance")
    return _problem(folder, "paper.yaml", {"legs": {"diameter": DIAMETER}})


def _angle_excess_deg(problem, path) -> np.ndarray:
    """Each joint's largest angle over the 20001 points less its limit, deg (18,)."""
    poses, deltas = path.curve(DENSE)
    angles = problem.robot.joint_angles(poses, deltas)
    return np.rad2deg(angles.max(axis=0) - problem.joint_limits)


def _least_distance(problem, path) -> np.ndarray:
    """Each pair's least axis distance over the 20001 points, mm (18,)."""
    poses, deltas = path.curve(DENSE)
    return problem.robot.leg_pair_distances(poses, deltas).min(axis=0)


def _rows_off(monkeypatch):
    """No joint or clearance row in any round's NLP."""

    def none(problem, chk, violations=()):
        return set(), set()

    monkeypatch.setattr(optimal_module, "_rows_near", none)


def test_the_nominal_delta_breaks_a_joint_limit_that_a_smaller_one_keeps(joint_problem):
    poses = nominal_of(joint_problem).poses(DENSE)
    robot = joint_problem.robot
    at_half = np.rad2deg(robot.joint_angles(poses, np.full(len(DENSE), 0.5)))
    assert at_half[:, 6].max() == pytest.approx(12.56, abs=0.01)  # hexapod platform 1
    chk = ho.check_poses(joint_problem, poses, 0.5)
    broken = {(v.measure, v.leg) for v in chk.violations(DENSE)}
    assert broken == {("joint_angle", 7)}, broken
    keeps = ho.check_poses(joint_problem, poses, 0.3)
    assert keeps.all_ok
    assert np.rad2deg(keeps.joint_angles.max()) == pytest.approx(12.24, abs=0.01)


@pytest.mark.parametrize("objective", ["smooth", "margin", "fast"])
def test_optimal_path_keeps_every_joint_angle_within_its_limit(joint_problem, objective):
    res = ho.plan_optimal(joint_problem, objective)
    assert res.certified, res.reason
    excess = _angle_excess_deg(joint_problem, res.path)
    assert excess.max() <= 0.0, excess
    assert excess[6] > -0.1  # joint 7 is what limits the path: it ends within 0.1 deg
    # the joints within 25 % of the limit at the seed (Delta 0.5): 1 and 7, 8
    assert res.info.joint_rows == [1, 7, 8]
    assert res.info.clearance_rows is None  # no leg diameter: no clearance rows
    assert len(res.info.rounds) == 1
    # the hexapod takes less of the rotation than the nominal 0.5 at the goal
    assert res.path.deltas[-1, 0] < 0.45, res.path.deltas[-1]


def test_without_the_joint_rows_the_optimal_path_breaks_the_limit(joint_problem, monkeypatch):
    _rows_off(monkeypatch)
    scalar = joint_problem.replace(optimal={"delta_per_freedom": False})
    res = ho.plan_optimal(scalar)
    assert res.status == "not_certified"
    assert "joint 1 (hexapod platform)" in res.reason, res.reason
    excess = _angle_excess_deg(joint_problem, res.path)
    assert excess[6] > 0.1, excess
    assert res.info.joint_rows == []


def test_optimal_path_keeps_the_legs_apart(clearance_problem):
    res = ho.plan_optimal(clearance_problem)
    assert res.certified, res.reason
    least = _least_distance(clearance_problem, res.path)
    assert least.min() >= DIAMETER, least
    assert least[9] < DIAMETER + 0.05  # legs 3-4 (pair 10) limit the path
    # the pairs within 25 % of the diameter of the limit: legs 1-2, 3-4 and 5-6
    assert res.info.clearance_rows == [1, 10, 15]
    assert res.info.joint_rows is None  # no joint limits: no joint rows


def test_without_the_clearance_rows_two_legs_come_too_close(clearance_problem, monkeypatch):
    _rows_off(monkeypatch)
    scalar = clearance_problem.replace(optimal={"delta_per_freedom": False})
    res = ho.plan_optimal(scalar)
    assert res.status == "not_certified"
    assert "legs 3-4 clearance" in res.reason, res.reason
    least = _least_distance(clearance_problem, res.path)
    assert least[9] < DIAMETER - 0.03, least


def test_a_row_broken_in_the_dense_check_is_added_in_the_next_round(joint_problem, monkeypatch):
    """With no row chosen by the band (rows only where the dense check finds a break), the
    ``margin`` objective's first round breaks joint 7 on its 101 points; the next round, on
    the same points, adds its row and is certified."""
    monkeypatch.setattr(optimal_module, "ROW_BAND", -1.0)
    res = ho.plan_optimal(joint_problem, "margin")
    assert res.certified, res.reason
    rounds = res.info.rounds
    assert [r.points for r in rounds] == [101, 101]
    assert [r.certified for r in rounds] == [False, True]
    assert res.info.joint_rows == [7]
    assert _angle_excess_deg(joint_problem, res.path).max() <= 0.0


def _structures(monkeypatch) -> list:
    built = []
    real = optimal_module.get_nlp

    def recording(robot, st):
        nlp, cached = real(robot, st)
        built.append((st, [b.name for b in nlp.declaration.constraints]))
        return nlp, cached

    monkeypatch.setattr(optimal_module, "get_nlp", recording)
    return built


def test_rows_only_where_the_problem_has_the_data(paper, joint_problem, monkeypatch):
    built = _structures(monkeypatch)
    ho.plan_optimal(paper)
    base = ["link", "legs", "det_hex_ratio", "det_tri_ratio", "offset"]
    assert [names for _, names in built] == [base]
    assert built[0][0].joints == () and built[0][0].pairs == ()
    built.clear()
    ho.plan_optimal(joint_problem)
    (st, names), *_ = built
    assert st.joints == (0, 6, 7) and st.pairs == ()
    assert names == [*base, "joint_1", "joint_7", "joint_8"]


def test_without_the_data_the_summary_has_no_row_keys():
    """joint_rows and clearance_rows appear in summary.json only where the robot has joint
    limits or a leg diameter: a plain problem's summary reads as it always did."""
    res = ho.plan_optimal(ho.load_problem(PROBLEMS / "nominal_ok.yaml"))
    info = res.info.to_dict()
    assert "joint_rows" not in info and "clearance_rows" not in info
    assert info["iterations"] > 0
