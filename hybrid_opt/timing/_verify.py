"""The checks every profile must pass, TOPP-RA's and the jerk-limited one.

Speeds (mm/s) and accelerations (mm/s^2) within the limits up to :data:`LIMIT_RTOL`, at
most :data:`MAX_ROWS` control periods, and the legs (mm) on the certified path with a
replay through forward kinematics (:func:`check_on_path`, :func:`replay`) within
:data:`REPLAY_TOL` (mm, rad).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from hybrid_opt.errors import KinematicsError, TimingError
from hybrid_opt.kinematics import forward_kinematics
from hybrid_opt.problem import LIMITS

if TYPE_CHECKING:
    from hybrid_opt.kinematics import Robot
    from hybrid_opt.paths import PlannedPath

__all__ = ["LIMIT_RTOL", "MAX_ROWS", "REPLAY_TOL", "STRETCH_SAFETY", "check_on_path", "replay"]

#: relative tolerance of the speed and acceleration checks
LIMIT_RTOL = 1e-9
#: a uniform time stretch (the fallback of the local correction; the jerk stage's) is made
#: this much larger than the dense check asks for, so that the control samples, which fall
#: between the check's points, honour the limits too
STRETCH_SAFETY = 1e-6
#: the longest profile written, in control periods (e.g. 500 s at 100 Hz): the verification
#: evaluates 20 points per period, and a longer profile takes minutes on this machine; a
#: profile estimated longer is refused before TOPP-RA runs (a unit mistake in v_max, often);
#: the problem files' limit (a task's dwells are counted against it at load)
MAX_ROWS = LIMITS["profile_rows"]
#: the replay must reproduce the path's pose within these (mm, rad)
REPLAY_TOL = (1e-6, 1e-8)


def check_on_path(
    robot: Robot, path: PlannedPath, s: np.ndarray, legs: np.ndarray, leg_tol: float, what: str
) -> tuple[float, float, float]:
    """A profile's legs (K, 9) at path parameters s (K,) on the certified path (within
    ``leg_tol`` mm) and a replay through forward kinematics (within :data:`REPLAY_TOL`);
    returns the three largest errors (mm, mm, rad).

    Raises
    ------
    TimingError
        The ``what`` profile (e.g. ``"jerk-limited "``) leaves its path.
    """
    poses, deltas = path.curve(s)
    leg_err = float(np.max(np.abs(robot.leg_lengths(poses, deltas) - legs)))
    pos_err, ang_err = replay(robot, legs, poses, deltas)
    if leg_err > leg_tol or pos_err > REPLAY_TOL[0] or ang_err > REPLAY_TOL[1]:
        raise TimingError(
            f"the {what}{path.method} profile leaves its path (legs {leg_err:.3g} mm, replay "
            f"{pos_err:.3g} mm, {ang_err:.3g} rad)"
        )
    return leg_err, pos_err, ang_err


def replay(
    robot: Robot, legs: np.ndarray, poses: np.ndarray, deltas: np.ndarray
) -> tuple[float, float]:
    """Forward kinematics of a profile's legs, each row from the previous row's set-point (as
    a controller would), against the path's poses; returns the largest errors (mm, rad)."""
    guess = np.vstack([poses[:1], poses[:-1]])
    guess_d = np.vstack([deltas[:1], deltas[:-1]])
    try:
        fk = forward_kinematics(robot, legs, guess, guess_d)
    except KinematicsError as exc:
        raise TimingError(f"replay of the profile failed: {exc}") from None
    err = fk.poses - poses
    return float(np.max(np.abs(err[:, :3]))), float(np.max(np.abs(err[:, 3:])))
