"""The joint-angle and leg-clearance figures of the outputs: the path CSV's two columns and
the summary's figures of the dense check, each only where the robot has its data.

Joint angles (docs/model.md): each joint's tilt from its leg's home direction, 18 joints in
the order of :data:`~hybrid_opt.kinematics.JOINT_NAMES`; reported in degrees. Clearance: the
distance between two legs' axes less the leg diameter, mm, 18 pairs in the order of
:data:`~hybrid_opt.kinematics.PAIRS`. Without ``joints.max_angle_deg`` (no joint limits)
there is no joint figure; without ``legs.diameter`` no clearance figure: the files then read
as they do for a robot that never had them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from hybrid_opt.certify import dense_u
from hybrid_opt.kinematics import (
    JOINT_NAMES,
    PAIRS,
    as_deltas,
    joint_angles_batch,
    pair_distances_batch,
)

if TYPE_CHECKING:
    from hybrid_opt.paths import PlannedPath
    from hybrid_opt.problem import Problem

__all__ = [
    "CLEARANCE_COLUMN",
    "JOINT_ANGLE_COLUMN",
    "has_clearance",
    "has_joint_limits",
    "joint_columns",
    "joint_figures",
    "joint_table",
    "merge_joint_figures",
    "pair_name",
]

#: the path CSV's column of each row's largest joint angle, deg (where the robot has joint
#: limits)
JOINT_ANGLE_COLUMN = "max_joint_angle_deg"
#: the path CSV's column of each row's smallest clearance (axis distance less the leg
#: diameter), mm (where the robot has a leg diameter)
CLEARANCE_COLUMN = "min_clearance"


def has_joint_limits(problem: Problem) -> bool:
    """Whether the robot declares joint tilt limits (``joints.max_angle_deg``)."""
    return problem.joint_limits is not None


def has_clearance(problem: Problem) -> bool:
    """Whether the robot declares a leg diameter (``legs.diameter``)."""
    return problem.robot.leg_diameter is not None


def pair_name(pair: int) -> str:
    """``"2-3"``: pair 1..18 of :data:`~hybrid_opt.kinematics.PAIRS` by its two legs."""
    a, b = PAIRS[pair - 1]
    return f"{a}-{b}"


def joint_columns(problem: Problem) -> list[str]:
    """The joint columns of ``<method>_path.csv``: :data:`JOINT_ANGLE_COLUMN` where the robot
    has joint limits, then :data:`CLEARANCE_COLUMN` where it has a leg diameter."""
    angles = [JOINT_ANGLE_COLUMN] if has_joint_limits(problem) else []
    return angles + ([CLEARANCE_COLUMN] if has_clearance(problem) else [])


def _angles_and_clearances(problem: Problem, poses: np.ndarray, deltas) -> tuple:
    """The 18 joint angles (N, 18), rad, or None, and the 18 clearances (N, 18), mm, or None,
    as the dense check (:func:`hybrid_opt.certify.check_poses`) evaluates them."""
    robot = problem.robot
    poses = np.atleast_2d(np.asarray(poses, dtype=float))
    deltas = as_deltas(deltas, poses.shape[0], bounded=False)
    angles = clear = None
    if has_joint_limits(problem):
        angles = joint_angles_batch(robot.geometry, poses, deltas)
    if has_clearance(problem):
        clear = pair_distances_batch(robot.geometry, poses, deltas) - robot.leg_diameter
    return angles, clear


def joint_table(problem: Problem, poses: np.ndarray, deltas) -> np.ndarray:
    """The joint columns of the path CSV at poses (N, 6), mm and rad, split by ``deltas``:
    shape (N, len(:func:`joint_columns`)): each row's largest joint angle (deg) and smallest
    clearance (mm)."""
    angles, clear = _angles_and_clearances(problem, poses, deltas)
    cols = []
    if angles is not None:
        cols.append(np.rad2deg(np.max(angles, axis=1)))
    if clear is not None:
        cols.append(np.min(clear, axis=1))
    n = np.atleast_2d(poses).shape[0]
    return np.column_stack(cols) if cols else np.empty((n, 0))


def joint_figures(problem: Problem, path: PlannedPath) -> dict:
    """The summary's joint and clearance figures of a path over its dense check (the
    certificate's grid, :func:`hybrid_opt.certify.dense_u`: 10 times the samples).

    Returns
    -------
    dict
        Where the robot has joint limits: ``max_joint_angle_deg`` (the largest of the 18
        angles, deg), ``max_joint_angle_at`` (that joint and where) and ``limiting_joint``
        (the joint of the smallest reserve to its limit: with one limit for all, the joint
        of the largest angle), each ``{"joint": name of JOINT_NAMES, "index": 1..18, "u",
        "angle_deg", "limit_deg", "reserve_deg"}`` (reserve = limit less angle; < 0 over
        the limit). Where it has a leg diameter: ``min_clearance`` (mm, axis distance less
        the diameter) and ``limiting_pair``: ``{"pair": "2-3", "index": 1..18 of PAIRS,
        "u", "clearance", "margin", "reserve"}`` (mm; margin = ``margins.clearance``,
        reserve = clearance less margin). Empty without either.
    """
    if not (has_joint_limits(problem) or has_clearance(problem)):
        return {}
    u = dense_u(len(path.u))
    poses, deltas = path.curve(u)
    angles, clear = _angles_and_clearances(problem, poses, deltas)
    out: dict = {}
    if angles is not None:
        limits = np.asarray(problem.joint_limits, dtype=float)
        reserve = limits[None, :] - angles

        def joint_at(flat: int) -> dict:
            i, k = np.unravel_index(flat, angles.shape)
            return {
                "joint": JOINT_NAMES[k],
                "index": int(k) + 1,
                "u": float(u[i]),
                "angle_deg": float(np.rad2deg(angles[i, k])),
                "limit_deg": float(np.rad2deg(limits[k])),
                "reserve_deg": float(np.rad2deg(reserve[i, k])),
            }

        out["max_joint_angle_deg"] = float(np.rad2deg(np.max(angles)))
        out["max_joint_angle_at"] = joint_at(int(np.argmax(angles)))
        out["limiting_joint"] = joint_at(int(np.argmin(reserve)))
    if clear is not None:
        margin = float(problem.margins.clearance)
        i, k = np.unravel_index(np.argmin(clear), clear.shape)
        out["min_clearance"] = float(clear[i, k])
        out["limiting_pair"] = {
            "pair": pair_name(int(k) + 1),
            "index": int(k) + 1,
            "u": float(u[i]),
            "clearance": float(clear[i, k]),
            "margin": margin,
            "reserve": float(clear[i, k]) - margin,
        }
    return out


def merge_joint_figures(parts: list[dict]) -> dict:
    """A task's joint and clearance figures from its segments' summaries (in order): the
    largest ``max_joint_angle_deg`` and where (``max_joint_angle_at``), the smallest
    ``min_clearance``, and the limiting joint and pair of the segment where each reserve is
    smallest; each place with its ``segment`` (0-based). Empty where the segments have no
    such figures."""
    out: dict = {}
    if parts and all("max_joint_angle_deg" in p for p in parts):
        top = max(range(len(parts)), key=lambda j: parts[j]["max_joint_angle_deg"])
        low = min(range(len(parts)), key=lambda j: parts[j]["limiting_joint"]["reserve_deg"])
        out["max_joint_angle_deg"] = parts[top]["max_joint_angle_deg"]
        out["max_joint_angle_at"] = {**parts[top]["max_joint_angle_at"], "segment": top}
        out["limiting_joint"] = {**parts[low]["limiting_joint"], "segment": low}
    if parts and all("min_clearance" in p for p in parts):
        low = min(range(len(parts)), key=lambda j: parts[j]["min_clearance"])
        out["min_clearance"] = parts[low]["min_clearance"]
        out["limiting_pair"] = {**parts[low]["limiting_pair"], "segment": low}
    return out
