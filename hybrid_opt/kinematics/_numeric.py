"""Batched numpy evaluation of :mod:`hybrid_opt.kinematics._model`.

Poses are arrays of shape (N, 6) ``[x, y, z, alpha, beta, gamma]`` (mm, rad, relative to
home); the split factor is a scalar, an array (N,) or an array (N, 3) (per freedom z, alpha,
beta). Work is done in chunks so the intermediate arrays stay in cache.
"""

from __future__ import annotations

import numpy as np

from hybrid_opt.errors import InputError
from hybrid_opt.kinematics._argument_types import describe
from hybrid_opt.kinematics._model import NUMPY_OPS, Geometry, inverse_kinematics, split_pose

CHUNK = 8192


def _real(value, what: str) -> np.ndarray:
    """``value`` as a float array, refusing what numpy would silently coerce (complex numbers
    lose their imaginary part, strings like "0.5" parse) or cannot stack (a ragged list)."""
    try:
        raw = np.asarray(value)
    except ValueError:  # numpy refuses rows of different lengths
        raise InputError(
            f"{what} must be an array with rows of one length, got a ragged list"
        ) from None
    if raw.dtype.kind not in "iuf":
        got = f"an array of {raw.dtype}" if isinstance(value, np.ndarray) else describe(value)
        raise InputError(f"{what} must be real numbers, got {got}")
    return raw.astype(float, copy=False)


def as_poses(poses: np.ndarray, what: str = "poses") -> np.ndarray:
    """Coerce poses to a float array of shape (N, 6) and check they are finite.

    Parameters
    ----------
    poses : array_like, shape (6,) or (N, 6)
        Real numbers (mm, rad).
    what : str
        The argument's name in the messages.

    Returns
    -------
    np.ndarray, shape (N, 6)

    Raises
    ------
    InputError
        Not real numbers, another shape, or not finite.
    """
    arr = _real(poses, what)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 6:
        raise InputError(f"{what} must have shape (N, 6), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{what} must be finite")
    return arr


#: rounding slack of the [0, 1] check of a split factor (a spline within its control points'
#: bounds may evaluate to 1 + 2e-16)
DELTA_SLACK = 1e-9


def as_deltas(delta: float | np.ndarray, n: int, bounded: bool = True) -> np.ndarray:
    """Broadcast a split factor to shape (n, 3) (columns: z, alpha, beta).

    Parameters
    ----------
    delta : float or array_like, shape (n,), (n, 3) or (1, 3)
        A shape (n,) array is one scalar split factor per pose (also when n == 3); give a
        per-freedom split factor as shape (n, 3) or (1, 3).
        Real numbers in [0, 1] (the share of z, alpha, beta the hexapod takes).
    n : int
        Number of poses.
    bounded : bool
        Refuse values outside [0, 1] (less :data:`DELTA_SLACK`); certification turns this
        off and reports such values as a violation of ``delta_bounds`` instead.

    Raises
    ------
    InputError
        Not real numbers, another shape, not finite or outside [0, 1].
    """
    arr = _real(delta, "delta")
    if arr.ndim == 0:
        out = np.full((n, 3), float(arr))
    elif arr.ndim == 1 and arr.shape[0] == n:
        out = np.repeat(arr[:, None], 3, axis=1)
    elif arr.ndim == 2 and arr.shape == (n, 3):
        out = arr.copy() if arr is delta else arr  # the caller's array is never shared
    elif arr.ndim == 2 and arr.shape == (1, 3):
        out = np.repeat(arr, n, axis=0)
    else:
        raise InputError(f"delta must be a scalar, shape ({n},) or ({n}, 3), got shape {arr.shape}")
    # the checks read the given values (not their broadcast copy), twice: min and max
    lo, hi = (float(arr.min()), float(arr.max())) if arr.size else (0.0, 0.0)
    if not (np.isfinite(lo) and np.isfinite(hi)):  # a nan makes both nan
        raise InputError("delta must be finite")
    if bounded and (lo < -DELTA_SLACK or hi > 1.0 + DELTA_SLACK):
        raise InputError(f"delta must lie in [0, 1], got values in [{lo:g}, {hi:g}]")
    return out


def _chunk_eval(geo: Geometry, poses: np.ndarray, deltas: np.ndarray, need: str) -> dict:
    cols = tuple(poses[:, k] for k in range(6))
    dl = tuple(deltas[:, k] for k in range(3))
    kin = inverse_kinematics(NUMPY_OPS, geo, cols, dl)
    result = {"legs": np.concatenate([kin.hex_legs, kin.tri_legs]).T}  # batch first (a view)
    if "H" in need:
        result["H"] = np.stack(kin.hex_rows).transpose(2, 0, 1)  # row k of H = hex_rows[k]
    if "J" in need:
        result["J"] = np.stack(kin.tri_columns).transpose(2, 1, 0)  # column k = tri_columns[k]
    if "det" in need:
        result["det_hex"] = kin.det_hex()
        result["det_tri"] = kin.det_tri()
    return result


def evaluate_batch(
    geo: Geometry, poses: np.ndarray, deltas: np.ndarray, need: str = "det"
) -> dict[str, np.ndarray]:
    """Evaluate legs (and H, J_T, determinants) for checked poses (N, 6) and deltas (N, 3).

    ``need`` is a string containing any of ``"H"``, ``"J"``, ``"det"``. The result holds
    ``legs`` (N, 9), and when asked ``H`` (N, 6, 6), ``J`` (N, 3, 3), ``det_hex`` and
    ``det_tri`` (N,). The determinants come from the model's own expansion
    (:func:`~hybrid_opt.kinematics._model.det6_laplace`), the same as the CasADi form's.
    """
    n = poses.shape[0]
    shapes = {"legs": (n, 9), "H": (n, 6, 6), "J": (n, 3, 3), "det_hex": (n,), "det_tri": (n,)}
    keys = ["legs"] + [k for k in ("H", "J") if k in need]
    if "det" in need:
        keys += ["det_hex", "det_tri"]
    out = {k: np.empty(shapes[k]) for k in keys}
    for lo in range(0, n, CHUNK):
        hi = min(n, lo + CHUNK)
        part = _chunk_eval(geo, poses[lo:hi], deltas[lo:hi], need)
        for k in keys:
            out[k][lo:hi] = part[k]
    return out


def split_batch(geo: Geometry, poses: np.ndarray, deltas: np.ndarray) -> dict[str, np.ndarray]:
    """Platform A poses and tripod coordinates of checked poses (N, 6) and deltas (N, 3).

    Returns ``p_a`` (N, 3) mm, ``r_a`` (N, 3, 3) and ``q_tri`` (N, 3) = (z_T mm, alpha_T rad,
    beta_T rad).
    """
    n = poses.shape[0]
    sp = split_pose(NUMPY_OPS, geo, tuple(poses.T), tuple(deltas.T))
    return {
        "p_a": vec_array(sp.p_a, n),
        "r_a": mat_array(sp.r_a, n),
        "q_tri": vec_array(sp.q_tri, n),
    }


def vec_array(v, n: int) -> np.ndarray:
    """A component vector of the model (three scalars or (N,) arrays) as an array (n, 3)."""
    out = np.empty((n, 3))
    for k in range(3):
        out[:, k] = v[k]
    return out


def mat_array(m, n: int) -> np.ndarray:
    """A component 3x3 matrix of the model (rows of scalars or (N,) arrays) as (n, 3, 3)."""
    out = np.empty((n, 3, 3))
    for i in range(3):
        for j in range(3):
            out[:, i, j] = m[i][j]
    return out


def leg_forces_batch(geo: Geometry, poses: np.ndarray, deltas: np.ndarray, load) -> np.ndarray:
    """Static leg forces (N, 9), N, compression positive, for checked poses (N, 6) and
    deltas (N, 3) under a :class:`~hybrid_opt.kinematics._loads.Load` (the model's
    :func:`~hybrid_opt.kinematics._loads.static_leg_forces`, evaluated in chunks)."""
    from hybrid_opt.kinematics._loads import static_leg_forces

    def fill(out, kin, cols):
        forces = static_leg_forces(NUMPY_OPS, geo, kin, cols, load)
        for k in range(9):
            out[:, k] = forces[k]

    return _by_chunks(geo, poses, deltas, 9, fill)


def _by_chunks(geo: Geometry, poses: np.ndarray, deltas: np.ndarray, width: int, fill):
    """An (N, width) array filled chunk by chunk: ``fill(out_rows, kin, pose_columns)`` with
    the model's kinematics of each chunk of poses (N, 6) and deltas (N, 3)."""
    n = poses.shape[0]
    out = np.empty((n, width))
    for lo in range(0, n, CHUNK):
        hi = min(n, lo + CHUNK)
        cols = tuple(poses[lo:hi, k] for k in range(6))
        dl = tuple(deltas[lo:hi, k] for k in range(3))
        fill(out[lo:hi], inverse_kinematics(NUMPY_OPS, geo, cols, dl), cols)
    return out


def joint_angles_batch(geo: Geometry, poses: np.ndarray, deltas: np.ndarray) -> np.ndarray:
    """The 18 joint angles (N, 18), rad in [0, pi], for checked poses (N, 6) and deltas
    (N, 3), in the order of :data:`~hybrid_opt.kinematics._joints.JOINT_NAMES`.

    Each is the angle between a leg's direction and its home direction in the frame of the
    body carrying the joint (:func:`~hybrid_opt.kinematics._joints.joint_directions`), as
    ``atan2(|d x h|, d . h)`` (accurate near 0, where ``arccos`` of the cosine is not).
    """
    from hybrid_opt.kinematics._joints import home_directions, joint_directions

    home = home_directions(geo)
    homes = (home.hex_base, home.hex_platform, home.tri_lower, home.tri_upper)

    def fill(out, kin, cols):
        first = 0
        for d, h in zip(joint_directions(NUMPY_OPS, geo, kin), homes, strict=True):
            m = h.shape[0]
            hk = [h[:, k : k + 1] for k in range(3)]
            dot = d[0] * hk[0] + d[1] * hk[1] + d[2] * hk[2]
            cx = d[1] * hk[2] - d[2] * hk[1]
            cy = d[2] * hk[0] - d[0] * hk[2]
            cz = d[0] * hk[1] - d[1] * hk[0]
            angle = np.arctan2(np.sqrt(cx * cx + cy * cy + cz * cz), dot)
            out[:, first : first + m] = np.broadcast_to(angle, (m, out.shape[0])).T
            first += m

    return _by_chunks(geo, poses, deltas, 18, fill)


def pair_distances_batch(geo: Geometry, poses: np.ndarray, deltas: np.ndarray) -> np.ndarray:
    """The 18 leg axis distances (N, 18), mm, for checked poses (N, 6) and deltas (N, 3), in
    the order of :data:`~hybrid_opt.kinematics._joints.PAIRS`: the exact distance between
    the two legs' joint-to-joint segments
    (:func:`~hybrid_opt.kinematics._joints.pair_distances_sq`). The clearance of a pair is
    this less the leg diameter."""
    from hybrid_opt.kinematics._joints import NUMPY_SELECT, pair_distances_sq

    def fill(out, kin, cols):
        hexapod, tripod = pair_distances_sq(NUMPY_OPS, NUMPY_SELECT, geo, kin)
        out[:, :15] = np.sqrt(hexapod).T
        out[:, 15:] = np.sqrt(tripod).T

    return _by_chunks(geo, poses, deltas, 18, fill)
