"""The paper's nominal path: the septic rest-to-rest polynomial (paper eqs. 15-17) from a
start pose to a goal pose, and the planning samples of u."""

from __future__ import annotations

import numpy as np

from hybrid_opt.errors import InputError

__all__ = ["nominal_poses", "sample_u", "septic"]


def septic(u) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The septic blend ``s(u) = 35u^4 - 84u^5 + 70u^6 - 20u^7`` and its first three derivatives.

    Parameters
    ----------
    u : array_like, shape (N,)
        Path parameter in [0, 1].

    Returns
    -------
    s, ds, dds, ddds : np.ndarray, shape (N,)
        Zero velocity, acceleration and jerk at both ends.
    """
    u = np.asarray(u, dtype=float)
    s = u**4 * (35 - 84 * u + 70 * u**2 - 20 * u**3)
    ds = 140 * u**3 * (1 - u) ** 3
    dds = 420 * u**2 * (1 - u) ** 2 * (1 - 2 * u)
    ddds = 840 * u * (1 - u) * (5 * u**2 - 5 * u + 1)
    return s, ds, dds, ddds


def sample_u(samples: int) -> np.ndarray:
    """``samples`` equally spaced values of u on [0, 1] (step tau = 1 / (samples - 1))."""
    if samples < 2:
        raise InputError(f"samples must be >= 2, got {samples}")
    return np.linspace(0.0, 1.0, samples)


def nominal_poses(start, goal, u, order: int = 0) -> np.ndarray:
    """Poses of the septic path ``P(u) = P0 + (P1 - P0) s(u)`` or their u-derivatives.

    Parameters
    ----------
    start, goal : array_like, shape (6,)
        Poses (mm, rad).
    u : array_like, shape (N,)
    order : int
        0 for the poses, 1..3 for d^k P / du^k.

    Returns
    -------
    np.ndarray, shape (N, 6)
    """
    if order not in (0, 1, 2, 3):
        raise InputError(f"order must be 0..3, got {order}")
    start = np.asarray(start, dtype=float)
    goal = np.asarray(goal, dtype=float)
    blend = septic(u)[order]
    out = (goal - start)[None, :] * blend[:, None]
    if order == 0:
        out = out + start[None, :]
    return out
