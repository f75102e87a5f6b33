"""Batched numpy evaluation of :mod:`hybrid_opt.kinematics.model`.

Poses are arrays of shape (N, 6) ``[x, y, z, alpha, beta, gamma]`` (mm, rad, relative to
home); the split factor is a scalar, an array (N,) or an array (N, 3) (per freedom z, alpha,
beta). Work is done in chunks so the intermediate arrays stay in cache.
"""

from __future__ import annotations

import numpy as np

from hybrid_opt.errors import InputError
from hybrid_opt.kinematics.model import NUMPY_OPS, Geometry, inverse_kinematics, split_pose

CHUNK = 8192


def check_poses(poses: np.ndarray) -> np.ndarray:
    """Coerce poses to a float array of shape (N, 6) and check they are finite.

    Parameters
    ----------
    poses : array_like, shape (6,) or (N, 6)

    Returns
    -------
    np.ndarray, shape (N, 6)
    """
    arr = np.asarray(poses, dtype=float)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 6:
        raise InputError(f"poses must have shape (N, 6), got {np.shape(poses)}")
    if not np.all(np.isfinite(arr)):
        raise InputError("poses must be finite")
    return arr


def check_deltas(delta: float | np.ndarray, n: int) -> np.ndarray:
    """Broadcast a split factor to shape (n, 3) (columns: z, alpha, beta).

    Parameters
    ----------
    delta : float or array_like, shape (n,), (n, 3) or (1, 3)
        A shape (n,) array is one scalar split factor per pose (also when n == 3); give a
        per-freedom split factor as shape (n, 3) or (1, 3).
    n : int
        Number of poses.
    """
    arr = np.asarray(delta, dtype=float)
    if arr.ndim == 0:
        out = np.full((n, 3), float(arr))
    elif arr.ndim == 1 and arr.shape[0] == n:
        out = np.repeat(arr[:, None], 3, axis=1)
    elif arr.ndim == 2 and arr.shape == (n, 3):
        out = arr.copy()
    elif arr.ndim == 2 and arr.shape == (1, 3):
        out = np.repeat(arr, n, axis=0)
    else:
        raise InputError(f"delta must be a scalar, shape ({n},) or ({n}, 3), got shape {arr.shape}")
    if not np.all(np.isfinite(out)):
        raise InputError("delta must be finite")
    return out


def _chunk_eval(geo: Geometry, poses: np.ndarray, deltas: np.ndarray, need: str):
    cols = tuple(poses[:, k] for k in range(6))
    dl = tuple(deltas[:, k] for k in range(3))
    kin = inverse_kinematics(NUMPY_OPS, geo, cols, dl)
    # views with the batch first; np.linalg.det copies each matrix into LAPACK's layout anyway
    legs = np.concatenate([kin.hex_legs, kin.tri_legs]).T
    result = {"legs": legs}
    if "H" in need or "det" in need:
        result["H"] = np.stack(kin.hex_rows).transpose(2, 0, 1)  # row k of H = hex_rows[k]
    if "J" in need or "det" in need:
        result["J"] = np.stack(kin.tri_columns).transpose(2, 1, 0)  # column k = tri_columns[k]
    return result


def det3(j: np.ndarray) -> np.ndarray:
    """Determinants of a batch of 3x3 matrices (N, 3, 3), by the triple product."""
    return (
        j[:, 0, 0] * (j[:, 1, 1] * j[:, 2, 2] - j[:, 1, 2] * j[:, 2, 1])
        - j[:, 0, 1] * (j[:, 1, 0] * j[:, 2, 2] - j[:, 1, 2] * j[:, 2, 0])
        + j[:, 0, 2] * (j[:, 1, 0] * j[:, 2, 1] - j[:, 1, 1] * j[:, 2, 0])
    )


def evaluate_batch(
    geo: Geometry, poses: np.ndarray, deltas: np.ndarray, need: str = "det"
) -> dict[str, np.ndarray]:
    """Evaluate legs (and H, J_T, determinants) for checked poses (N, 6) and deltas (N, 3).

    ``need`` is a string containing any of ``"H"``, ``"J"``, ``"det"``. The result holds
    ``legs`` (N, 9), and when asked ``H`` (N, 6, 6), ``J`` (N, 3, 3), ``det_hex`` and
    ``det_tri`` (N,).
    """
    n = poses.shape[0]
    out: dict[str, np.ndarray] = {"legs": np.empty((n, 9))}
    if "H" in need:
        out["H"] = np.empty((n, 6, 6))
    if "J" in need:
        out["J"] = np.empty((n, 3, 3))
    if "det" in need:
        out["det_hex"] = np.empty(n)
        out["det_tri"] = np.empty(n)
    for lo in range(0, n, CHUNK):
        hi = min(n, lo + CHUNK)
        part = _chunk_eval(geo, poses[lo:hi], deltas[lo:hi], need)
        out["legs"][lo:hi] = part["legs"]
        if "H" in need:
            out["H"][lo:hi] = part["H"]
        if "J" in need:
            out["J"][lo:hi] = part["J"]
        if "det" in need:
            out["det_hex"][lo:hi] = np.linalg.det(part["H"])
            out["det_tri"][lo:hi] = det3(part["J"])
    return out


def split_batch(geo: Geometry, poses: np.ndarray, deltas: np.ndarray) -> dict[str, np.ndarray]:
    """Platform A poses and tripod coordinates of checked poses (N, 6) and deltas (N, 3).

    Returns ``p_a`` (N, 3) mm, ``r_a`` (N, 3, 3) and ``q_tri`` (N, 3) = (z_T mm, alpha_T rad,
    beta_T rad).
    """
    n = poses.shape[0]
    sp = split_pose(NUMPY_OPS, geo, tuple(poses.T), tuple(deltas.T))
    p_a = np.empty((n, 3))
    q = np.empty((n, 3))
    for k in range(3):
        p_a[:, k] = sp.p_a[k]
        q[:, k] = sp.q_tri[k]
    r_a = np.empty((n, 3, 3))
    for i in range(3):
        for j in range(3):
            r_a[:, i, j] = sp.r_a[i][j]
    return {"p_a": p_a, "r_a": r_a, "q_tri": q}
