"""Forward kinematics: from nine leg lengths back to the end-effector pose (Newton's method).

The hexapod is solved for platform A's pose, with the Jacobian ``d l / d(p, omega) = H^T``
(omega: a small rotation in base-frame axes, applied as ``R <- exp(omega) R``); the tripod is
solved for ``q_T`` with its analytic Jacobian ``J_T``. Both are vectorised over N poses and
start from a given initial guess (a pose and a split factor), as a controller replaying a
profile would start from its previous set-point.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hybrid_opt.errors import InputError, KinematicsError
from hybrid_opt.kinematics._argument_types import describe, require
from hybrid_opt.kinematics._model import (
    NUMPY_OPS,
    hexapod_leg_vectors,
    matmul,
    rot_x,
    rot_y,
    tripod_leg_vectors,
)
from hybrid_opt.kinematics._numeric import _real, as_deltas, as_poses, mat_array
from hybrid_opt.kinematics._robot import Robot


@dataclass(frozen=True)
class ForwardResult:
    """Poses found by forward kinematics.

    Attributes
    ----------
    poses : np.ndarray, shape (N, 6)
        End-effector poses relative to home, mm and rad.
    q_tri : np.ndarray, shape (N, 3)
        Tripod coordinates (z_T mm, alpha_T rad, beta_T rad).
    iterations : int
        Newton iterations used (the larger of hexapod and tripod).
    residual : float
        Largest leg-length residual at the solution, mm.
    """

    poses: np.ndarray
    q_tri: np.ndarray
    iterations: int
    residual: float


def _rodrigues(w: np.ndarray) -> np.ndarray:
    """Rotation matrices (N, 3, 3) of rotation vectors (N, 3)."""
    theta = np.linalg.norm(w, axis=1)
    k = np.zeros_like(w)
    nz = theta > 1e-15
    k[nz] = w[nz] / theta[nz, None]
    kx = np.zeros((w.shape[0], 3, 3))
    kx[:, 0, 1], kx[:, 0, 2] = -k[:, 2], k[:, 1]
    kx[:, 1, 0], kx[:, 1, 2] = k[:, 2], -k[:, 0]
    kx[:, 2, 0], kx[:, 2, 1] = -k[:, 1], k[:, 0]
    s = np.sin(theta)[:, None, None]
    c = np.cos(theta)[:, None, None]
    return np.eye(3)[None] + s * kx + (1 - c) * (kx @ kx)


def euler_xyz_from_matrix(r: np.ndarray) -> np.ndarray:
    """Angles (alpha, beta, gamma) rad, shape (N, 3), of ``R = Rx(alpha) Ry(beta) Rz(gamma)``."""
    beta = np.arcsin(np.clip(r[:, 0, 2], -1.0, 1.0))
    alpha = np.arctan2(-r[:, 1, 2], r[:, 2, 2])
    gamma = np.arctan2(-r[:, 0, 1], r[:, 0, 0])
    return np.column_stack([alpha, beta, gamma])


def _legs_xyz(components, n: int, m: int) -> np.ndarray:
    """Stack three leg-wise components into an array (m, n, 3)."""
    return np.stack([np.broadcast_to(c, (m, n)) for c in components], axis=-1)


def _hexapod_residual(geo, p, r, legs):
    n = p.shape[0]
    pc = tuple(p[:, k] for k in range(3))
    rc = tuple(tuple(r[:, i, j] for j in range(3)) for i in range(3))
    vec, arm = hexapod_leg_vectors(NUMPY_OPS, geo, pc, rc)
    vv = _legs_xyz(vec, n, 6)
    length = np.linalg.norm(vv, axis=-1)  # (6, n)
    s = vv / length[..., None]
    res = length.T - legs[:, :6]
    jt = np.empty((n, 6, 6))  # rows: d l_i / d(p, omega) = column i of H
    jt[:, :, :3] = s.transpose(1, 0, 2)
    jt[:, :, 3:] = np.cross(_legs_xyz(arm, n, 6), s).transpose(1, 0, 2)
    return res, jt


def _tripod_residual(geo, q, legs):
    n = q.shape[0]
    v, dv = tripod_leg_vectors(NUMPY_OPS, geo, tuple(q[:, k] for k in range(3)))
    vv = _legs_xyz(v, n, 3)
    length = np.linalg.norm(vv, axis=-1)  # (3, n)
    res = length.T - legs[:, 6:]
    jac = np.empty((n, 3, 3))
    for k in range(3):
        jac[:, :, k] = ((vv * _legs_xyz(dv[k], n, 3)).sum(axis=-1) / length).T
    return res, jac


def _newton_step(jac: np.ndarray, res: np.ndarray, what: str) -> np.ndarray:
    if not np.all(np.isfinite(res)):
        raise KinematicsError(
            f"forward kinematics of the {what} diverged: start from a closer guess"
        )
    try:
        return np.linalg.solve(jac, -res[:, :, None])[:, :, 0]
    except np.linalg.LinAlgError:
        raise KinematicsError(
            f"forward kinematics met a singular {what} Jacobian: the legs describe a singular "
            "configuration or the guess is too far"
        ) from None


def forward_kinematics(
    robot, legs, guess_poses, guess_delta=0.5, tol: float = 1e-10, max_iter: int = 50
) -> ForwardResult:
    """End-effector poses from leg lengths.

    Parameters
    ----------
    robot : Robot
    legs : array_like, shape (N, 9)
        Leg lengths l1..l9, mm.
    guess_poses : array_like, shape (N, 6)
        Initial guesses of the poses (mm, rad).
    guess_delta : float or array_like, shape (N,) or (N, 3)
        Split factor that turns the guesses into initial platform and tripod poses.
    tol : float
        Convergence tolerance on the leg residual, mm (positive).
    max_iter : int
        Newton iterations per stage (at least 1).

    Raises
    ------
    InputError
        ``robot`` is not a Robot; ``legs``, ``guess_poses`` or ``guess_delta`` not real,
        finite and of the shapes above (the message names the argument); ``tol`` or
        ``max_iter`` out of range.
    KinematicsError
        Newton did not converge for some pose (e.g. a singular configuration or a guess in
        another assembly mode); the message says which and by how much.
    """
    require(robot, Robot, "robot", "a Robot (hybrid_opt.load_robot(file) or a problem's .robot)")
    legs = np.atleast_2d(_real(legs, "legs"))
    guess = as_poses(guess_poses, "guess_poses")
    if legs.shape != (guess.shape[0], 9):
        raise InputError(f"legs must have shape ({guess.shape[0]}, 9), got {legs.shape}")
    if not np.all(np.isfinite(legs)):
        raise InputError("legs must be finite")
    if not (isinstance(tol, int | float) and not isinstance(tol, bool) and 0.0 < tol < np.inf):
        raise InputError(f"tol must be a positive number of mm, got {describe(tol)}")
    if isinstance(max_iter, bool) or not isinstance(max_iter, int | np.integer) or max_iter < 1:
        raise InputError(f"max_iter must be an integer >= 1, got {describe(max_iter)}")
    geo = robot.geometry
    sp = robot.split(guess, as_deltas(guess_delta, guess.shape[0]))
    p, r, q = sp["p_a"].copy(), sp["r_a"].copy(), sp["q_tri"].copy()

    it_hex = 0
    for it_hex in range(1, max_iter + 1):  # noqa: B007 - the count is reported
        res, jt = _hexapod_residual(geo, p, r, legs)
        if np.max(np.abs(res)) < tol:
            break
        step = _newton_step(jt, res, "hexapod")
        p = p + step[:, :3]
        r = _rodrigues(step[:, 3:]) @ r
    res_hex, _ = _hexapod_residual(geo, p, r, legs)

    it_tri = 0
    for it_tri in range(1, max_iter + 1):  # noqa: B007 - the count is reported
        res, jac = _tripod_residual(geo, q, legs)
        if np.max(np.abs(res)) < tol:
            break
        q = q + _newton_step(jac, res, "tripod")
    res_tri, _ = _tripod_residual(geo, q, legs)

    worst = np.max(np.abs(np.column_stack([res_hex, res_tri])), axis=1)
    if not np.all(np.isfinite(worst)) or np.max(worst) > max(1e3 * tol, 1e-7):
        k = int(np.nanargmax(np.where(np.isfinite(worst), worst, np.inf)))
        raise KinematicsError(
            f"forward kinematics did not converge at pose {k} (leg residual {worst[k]:.3g} mm "
            f"after {max_iter} iterations): start from a closer guess"
        )

    # compose T_tool = T_BA @ T_AE(q) @ Trans(tool)
    n = q.shape[0]
    r_ae = mat_array(matmul(rot_x(NUMPY_OPS, q[:, 1]), rot_y(NUMPY_OPS, q[:, 2])), n)
    tool = geo.tool_offset
    p_ae = (r_ae @ tool) + np.column_stack([np.zeros(n), np.zeros(n), geo.h_tri + q[:, 0]])
    p_tool = p + np.einsum("nij,nj->ni", r, p_ae)
    r_e = r @ r_ae
    home = np.array([tool[0], tool[1], geo.h_hex + geo.h_tri + tool[2]])
    poses = np.column_stack([p_tool - home, euler_xyz_from_matrix(r_e)])
    return ForwardResult(
        poses=poses, q_tri=q, iterations=max(it_hex, it_tri), residual=float(np.max(worst))
    )
