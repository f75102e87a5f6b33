"""The checks of a path CSV: the legs within their strokes, every written column against
the model at the row's pose and Delta, the first and last rows at start and goal, the
singularity-free condition at the rows, and between them (linear in leg space, and on the
planner's own curve when there is one).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from hybrid_opt.certify import check_poses
from hybrid_opt.kinematics import joint_angles_batch, leg_forces_batch, pair_distances_batch
from hybrid_opt.runs._verifier_condition import (
    _condition_measures,
    _record_strokes,
    _worst_condition,
)
from hybrid_opt.runs._verifier_log import _Log, _Measure, _Where
from hybrid_opt.runs._verifier_replay import _replay_points
from hybrid_opt.runs._verifier_table import DELTA, LEGS, POSE, Table
from hybrid_opt.runs._verifier_tolerances import POSE_TOL_CURVE

if TYPE_CHECKING:
    from hybrid_opt.problem import Problem

__all__: list[str] = []  # the verification's own helpers, nothing public


def _derived(problem: Problem, table: Table) -> list[tuple[list[str], Callable]]:
    """The written columns the model gives at a pose and Delta, each with its function
    ``(poses, deltas) -> (N, C)``."""
    robot, geo = problem.robot, problem.robot.geometry

    def legs(p, d):
        return robot.evaluate(p, d, any_delta=True)["legs"]

    def ratios(p, d):
        ev = robot.evaluate(p, d, any_delta=True)
        return np.column_stack([ev["det_hex_ratio"], ev["det_tri_ratio"]])

    def forces(p, d):
        return leg_forces_batch(geo, p, d, problem.load)

    def angle(p, d):
        return np.rad2deg(joint_angles_batch(geo, p, d).max(axis=1))[:, None]

    def clearance(p, d):
        return (pair_distances_batch(geo, p, d) - robot.leg_diameter).min(axis=1)[:, None]

    out = [(LEGS, legs)]
    if table.has(["det_hex_ratio", "det_tri_ratio"]):
        out.append((["det_hex_ratio", "det_tri_ratio"], ratios))
    if table.has(["f1"]) and problem.force_limits is not None:
        out.append(([f"f{i}" for i in range(1, 10)], forces))
    if table.has(["max_joint_angle_deg"]) and problem.joint_limits is not None:
        out.append((["max_joint_angle_deg"], angle))
    if table.has(["min_clearance"]) and robot.leg_diameter is not None:
        out.append((["min_clearance"], clearance))
    return out


#: central-difference steps of the sensitivities to the printed pose and Delta (mm, rad, 1)
_STEPS = np.array([1e-4, 1e-4, 1e-4, 1e-7, 1e-7, 1e-7, 1e-7, 1e-7, 1e-7])


def _columns_check(log: _Log, problem: Problem, table: Table, poses, deltas, where: _Where):
    """Each written column against the model at the row's pose and Delta, within its own
    quantum, the quanta of the pose and Delta carried through the model's first-order
    sensitivity, and a relative 1e-9 of rounding."""
    q_in = np.hstack([table.q(POSE), table.q(DELTA)])
    base = np.hstack([poses, deltas])
    measures, worst, names = [], 0.0, []
    for cols, fn in _derived(problem, table):
        names.append(cols[0] if len(cols) == 1 else f"{cols[0]}..{cols[-1]}")
        value = fn(poses, deltas)
        with np.errstate(all="ignore"):
            sens = np.zeros_like(value)
            for j in range(9):
                up, dn = base.copy(), base.copy()
                up[:, j] += _STEPS[j]
                dn[:, j] -= _STEPS[j]
                diff = fn(up[:, :6], up[:, 6:]) - fn(dn[:, :6], dn[:, 6:])
                sens += np.abs(diff) / (2 * _STEPS[j]) * q_in[:, j : j + 1]
        written = table.stack(cols)
        tol = table.q(cols) + np.nan_to_num(sens, nan=np.inf) + 1e-9 * (1 + np.abs(value))
        err = np.abs(written - value)
        worst = max(worst, float(np.nanmax(err / tol)))
        bad = ~(err <= tol)
        measures.append(
            _Measure(
                "column",
                bad,
                err / tol,
                written,
                value,
                lambda k, v, lim, c=cols: (
                    f"column {c[k - 1]} reads {v:.10g}, the model gives "
                    f"{lim:.10g} at the row's pose and Delta"
                ),
            )
        )
    log.record(
        "written columns agree with the model at the rows",
        where,
        measures,
        f"{', '.join(names)}; largest difference {worst:.3g} of its tolerance",
    )
    unchecked = []
    if table.has(["f1"]) and problem.force_limits is None:
        unchecked.append("f1..f9")
    if table.has(["max_joint_angle_deg"]) and problem.joint_limits is None:
        unchecked.append("max_joint_angle_deg")
    if table.has(["min_clearance"]) and problem.robot.leg_diameter is None:
        unchecked.append("min_clearance")
    if unchecked:
        log.note(f"{', '.join(unchecked)} not checked: the robot has no data for them")


def _ends(log: _Log, problem: Problem, poses, q_pose, where: _Where, name: str):
    """The first row's pose at the problem's start and the last row's at its goal, within
    :data:`POSE_TOL_CURVE` and the poses' own quanta."""
    ends = [0, len(poses) - 1]
    tol = np.array([POSE_TOL_CURVE[0]] * 3 + [POSE_TOL_CURVE[1]] * 3) + q_pose[ends]
    err = np.abs(poses[ends] - np.vstack([problem.start, problem.goal]))
    sub = _Where(
        where.position[ends],
        where.row[ends],
        None if where.t is None else where.t[ends],
        where.u[ends],
        0,
    )
    bad = ~(err <= tol)
    measures = []
    for i, end in enumerate(("start", "goal")):
        mask = np.zeros_like(bad)
        mask[i] = bad[i]
        measures.append(
            _Measure(
                end,
                mask,
                err / tol,
                err,
                tol,
                lambda k, v, lim, e=end: (
                    f"{POSE[k - 1]} {v:.6g} away from the problem's {e} (tolerance {lim:.3g})"
                ),
                legs=False,
            )
        )
    log.record(name, sub, measures)


def _verify_path(problem: Problem, table: Table, log: _Log, factor: int, planned) -> None:
    u = table.values["u"]
    poses, deltas, legs = table.stack(POSE), table.stack(DELTA), table.stack(LEGS)
    rows = _Where.rows(u)
    _record_strokes(log, problem, legs, rows)
    _columns_check(log, problem, table, poses, deltas, rows)
    _ends(log, problem, poses, table.q(POSE), rows, "first and last rows at start and goal")
    chk = check_poses(problem, poses, deltas)
    log.record(
        "singularity-free at the rows (their pose and Delta)",
        rows,
        _condition_measures(chk),
        _worst_condition(chk),
    )
    if len(u) < 2:
        log.note("one row: nothing between rows to check")
        return
    gaps = _Where.gaps(u, None, factor)
    _between_rows(log, problem, gaps, legs, table.q(LEGS), poses, deltas, factor)
    if planned is not None:
        curve, label = planned
        dense = _Where.gaps(u, None, factor)
        pp, dd = curve(dense.u)
        chk = check_poses(problem, pp, dd)
        log.record(
            f"between rows on {label} ({factor - 1} points a gap)",
            dense,
            _condition_measures(chk),
            _worst_condition(chk),
        )


def _between_rows(log, problem, gaps, legs, q_legs, guess_poses, guess_deltas, factor) -> None:
    """Record the condition between rows as a controller joins them: the legs (N, 9), mm,
    interpolated linearly at ``gaps`` and taken back to poses by forward kinematics (from
    the row before's pose and Delta); ``q_legs`` are the legs' print precisions."""
    r = gaps.row
    w = (gaps.position - r)[:, None]
    between = (1 - w) * legs[r] + w * legs[r + 1]
    q_between = (1 - w) * q_legs[r] + w * q_legs[r + 1]
    q_rows = (1.0 - guess_deltas) * guess_poses[:, [2, 3, 4]]  # q_T = (1 - Delta) x
    chord = (
        (1 - w) * guess_poses[r] + w * guess_poses[r + 1],
        (1 - w) * q_rows[r] + w * q_rows[r + 1],
    )
    rp, rd, _, replay = _replay_points(
        problem, between, q_between, guess_poses[r], guess_deltas[r], chord
    )
    chk = check_poses(problem, rp, rd)
    log.record(
        f"between rows, linear in leg space ({factor - 1} points a gap, forward kinematics)",
        gaps,
        [replay, *_condition_measures(chk, stroke=False)],
        _worst_condition(chk),
    )
