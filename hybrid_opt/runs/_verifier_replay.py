"""Forward kinematics of many leg sets for the verification: poses and the split's Delta,
their uncertainty from the legs' printed quanta, the measure of the sets that cannot be
replayed, and the sequential replay of a profile's rows as a controller does it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from hybrid_opt.errors import KinematicsError
from hybrid_opt.kinematics import forward_kinematics
from hybrid_opt.runs._verifier_log import _above, _Measure
from hybrid_opt.runs._verifier_tolerances import REPLAY_LEG_TOL

if TYPE_CHECKING:
    from hybrid_opt.problem import Problem

__all__ = ["SPLIT_ROUNDING"]


def _forward(problem: Problem, legs, guess, guess_d) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Poses (N, 6) and tripod coordinates (N, 3) of leg sets (N, 9), and a mask of the sets
    whose Newton iteration did not converge (their rows nan). The guesses' Deltas are taken
    into [0, 1] (they only start the iteration)."""
    robot = problem.robot
    n = len(legs)
    guess_d = np.clip(guess_d, 0.0, 1.0)
    try:
        fk = forward_kinematics(robot, legs, guess, guess_d)
        return fk.poses, fk.q_tri, np.zeros(n, dtype=bool)
    except KinematicsError:
        pass
    poses, q = np.full((n, 6), np.nan), np.full((n, 3), np.nan)
    failed = np.zeros(n, dtype=bool)
    for i in range(n):  # a broken file: find the sets that fail, one by one
        try:
            fk = forward_kinematics(robot, legs[i : i + 1], guess[i : i + 1], guess_d[i : i + 1])
            poses[i], q[i] = fk.poses[0], fk.q_tri[0]
        except KinematicsError:
            failed[i] = True
    return poses, q, failed


#: the split's residual forward kinematics leaves (z mm, alpha, beta rad): it converges to
#: 1e-10 mm in the legs, levers of 50 mm and more
SPLIT_ROUNDING = np.array([1e-9, 1e-11, 1e-11])


def _split_deltas(problem: Problem, poses, q_tri, guess_d, slack=0.0):
    """The Deltas (N, 3) of each pose's split as forward kinematics found it, ``q_T = (1 -
    Delta) (z, alpha, beta)``: the exact one (the guess where a freedom is exactly 0), and
    the one the condition is evaluated at: the nearest within ``delta_bounds`` where that
    gives ``q_T`` within the rounding and ``slack`` (N, 3) (the uncertainty of ``q_T`` and
    the pose from the legs' quanta): a freedom near 0 leaves its Delta undetermined."""
    x = poses[:, [2, 3, 4]]
    lo, hi = problem.delta_bounds
    with np.errstate(divide="ignore", invalid="ignore"):
        raw = 1.0 - q_tri / x
    exact = np.where(np.isfinite(raw), raw, guess_d)
    clipped = np.clip(exact, lo, hi)
    residual = np.abs(q_tri - (1.0 - clipped) * x)
    return exact, np.where(residual <= SPLIT_ROUNDING + slack, clipped, exact)


def _sensitivity(problem, legs, poses, deltas, q_legs) -> tuple[np.ndarray, np.ndarray]:
    """How far the replayed poses (N, 6) and tripod coordinates (N, 3) may move within the
    legs' quanta ``q_legs`` (N, 9): central differences of forward kinematics in each leg,
    times its quantum (zero for a file at full precision: rounding is in the tolerances)."""
    out_p, out_q = np.zeros_like(poses), np.zeros((len(poses), 3))
    if np.max(q_legs, initial=0.0) <= 1e-11:
        return out_p, out_q
    h = 1e-5
    for j in range(9):
        step = np.zeros(9)
        step[j] = h
        up_p, up_q, _ = _forward(problem, legs + step, poses, deltas)
        dn_p, dn_q, _ = _forward(problem, legs - step, poses, deltas)
        scale = q_legs[:, j : j + 1] / (2 * h)
        out_p += np.abs(up_p - dn_p) * scale
        out_q += np.abs(up_q - dn_q) * scale
    bad = ~np.isfinite(out_p).all(axis=1)
    out_p[bad], out_q[bad] = np.inf, np.inf
    return out_p, out_q


def _replayed(
    problem: Problem, legs, q_legs, fk, chord=None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, _Measure]:
    """Poses, the Deltas the condition is evaluated at, the poses' uncertainty from the
    legs' quanta, and the measure of the leg sets that cannot be replayed (no convergence,
    or a split no Delta gives: the exact split's legs away from the file's), from forward
    kinematics' results ``fk`` = (poses, q_T, failed, guesses, guessed Deltas).

    ``chord`` = (poses (N, 6), q_T (N, 3)): for points between rows, the rows' poses and
    tripod coordinates joined linearly. A leg-space interpolation leaves the family of
    Delta splits by about its distance from that chord, so the split's slack grows by it: a
    freedom whose total is within it of 0 (a rotation held at 0 along the path) has its
    Delta undetermined there, not out of its bounds."""
    poses, q, failed, guess, guess_d = fk
    safe = np.where(failed[:, None], guess, poses)
    q = np.where(failed[:, None], 0.0, q)
    sens_p, sens_q = _sensitivity(problem, legs, safe, guess_d, q_legs)
    slack = sens_q + sens_p[:, [2, 3, 4]]
    if chord is not None:
        off = np.abs(safe - chord[0])[:, [2, 3, 4]] + np.abs(q - chord[1])
        slack = slack + np.nan_to_num(off, nan=0.0)
    exact, used = _split_deltas(problem, safe, q, guess_d, slack)
    back = problem.robot.evaluate(safe, exact, any_delta=True)["legs"]
    err = np.where(failed, np.inf, np.max(np.abs(back - legs), axis=1))
    tol = REPLAY_LEG_TOL + q_legs.sum(axis=1)
    m = _above(
        "replay",
        err[:, None],
        tol[:, None],
        0.0,
        lambda k, v, lim: (
            "forward kinematics does not reach these legs"
            if not np.isfinite(v)
            else f"the replayed pose and Delta give legs {v:.3g} mm away from the file's "
            f"(tolerance {lim:.3g} mm)"
        ),
        legs=False,
    )
    return safe, used, sens_p, m


def _replay_points(problem: Problem, legs, q_legs, guess, guess_d, chord=None):
    """:func:`_replayed` of leg sets, each from its own guess (``chord``: see there)."""
    poses, q, failed = _forward(problem, legs, guess, guess_d)
    return _replayed(problem, legs, q_legs, (poses, q, failed, guess, guess_d), chord)


def _sequential(problem, legs, first_guess, first_d):
    """Forward kinematics of each row from the previous row's pose and Delta, as a
    controller replays a profile (vectorised: from the guesses, then again from the results
    shifted by a row, and row by row only where the two differ)."""
    poses, q, failed = _forward(problem, legs, first_guess, first_d)
    if failed.any():
        return poses, q, failed
    _, d = _split_deltas(problem, poses, q, first_d)
    prev_p = np.vstack([first_guess[:1], poses[:-1]])
    prev_d = np.vstack([first_d[:1], d[:-1]])
    again, q2, failed2 = _forward(problem, legs, prev_p, prev_d)
    if not failed2.any() and np.max(np.abs(again - poses)) < 1e-9:
        return again, q2, failed2
    out_p, out_q = np.empty_like(poses), np.empty_like(q)
    fail = np.zeros(len(legs), dtype=bool)
    g, gd = first_guess[:1], first_d[:1]
    for i in range(len(legs)):
        p1, q1, f1 = _forward(problem, legs[i : i + 1], g, gd)
        out_p[i], out_q[i], fail[i] = p1[0], q1[0], f1[0]
        if not f1[0]:
            g, gd = p1, _split_deltas(problem, p1, q1, gd)[1]
    return out_p, out_q, fail
