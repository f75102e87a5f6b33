"""Leg forces of a moving load, rebuilt by hand for the force tests (not collected by pytest).

Independent of the model's force code (``hybrid_opt.kinematics._loads`` and
``dynamic_forces_function``): only the split of a pose (:meth:`Robot.split`), H
(:meth:`Robot.hexapod_matrix`) and J_T (:meth:`Robot.tripod_jacobian`) come from the library.
Each frame's centre p and rotation R are finite-differenced along the motion: in time along a
motion ``X(t)`` (:func:`hand_forces`), or in the path parameter along a path ``q(u)`` moving
with given u' and u'' (:func:`path_forces`, the chain rule applied to the differences). A
body's com acceleration is ``p'' + R'' com``, its angular velocity ``w = vee(R' R^T)`` and
``w' = vee(skew(R'' R^T))`` (``R' R'^T`` is symmetric). The support wrench of each body is
``F = 1e-3 m (a - g)``, ``M = 1e-3 (I w' + w x I w) + (c - p) x F`` (I in base axes;
docs/model.md) and the forces solve ``H f = W_A`` and ``J_T^T f = J_E^T W_E`` with
:func:`numpy.linalg.solve`, ``J_E`` (the twist of E per unit rate of q_T, A held still) by
complex-step derivatives of E's frame in q_T.

Units: mm, rad, s, kg, N, N mm.
"""

from __future__ import annotations

import numpy as np

__all__ = ["frames", "hand_forces", "path_forces", "rot_xyz", "static_forces"]


def _rx(a):
    c, s = np.cos(a), np.sin(a)
    one, zero = np.ones_like(a), np.zeros_like(a)
    return np.stack([one, zero, zero, zero, c, -s, zero, s, c], axis=-1).reshape(*a.shape, 3, 3)


def _ry(b):
    c, s = np.cos(b), np.sin(b)
    one, zero = np.ones_like(b), np.zeros_like(b)
    return np.stack([c, zero, s, zero, one, zero, -s, zero, c], axis=-1).reshape(*b.shape, 3, 3)


def _rz(g):
    c, s = np.cos(g), np.sin(g)
    one, zero = np.ones_like(g), np.zeros_like(g)
    return np.stack([c, -s, zero, s, c, zero, zero, zero, one], axis=-1).reshape(*g.shape, 3, 3)


def rot_xyz(angles: np.ndarray) -> np.ndarray:
    """Rx(alpha) Ry(beta) Rz(gamma) of angles (N, 3): (N, 3, 3)."""
    return _rx(angles[:, 0]) @ _ry(angles[:, 1]) @ _rz(angles[:, 2])


def _e_frame_in_a(geo, q_tri: np.ndarray):
    """E's centre in A's frame (N, 3) and E's rotation relative to A (N, 3, 3) of q_T."""
    up = np.zeros((len(q_tri), 3), dtype=q_tri.dtype)
    up[:, 2] = q_tri[:, 0] + geo.h_tri
    return up, _rx(q_tri[:, 1]) @ _ry(q_tri[:, 2])


def frames(robot, poses: np.ndarray, deltas: np.ndarray) -> dict[str, np.ndarray]:
    """Centres and rotations of A and E (base frame) of poses (N, 6) split by deltas (N, 3);
    A from the model's split, E from the pose itself (checked against A carrying the tripod)."""
    geo = robot.geometry
    sp = robot.split(poses, deltas)
    r_e = rot_xyz(poses[:, 3:])
    home_tool = np.array([0.0, 0.0, geo.h_hex + geo.h_tri]) + geo.tool_offset
    p_tool = poses[:, :3] + home_tool
    p_e = p_tool - np.einsum("nij,j->ni", r_e, geo.tool_offset)
    up, r_ae = _e_frame_in_a(geo, sp["q_tri"])
    # E rides on A through the tripod: the split must put it where the pose says
    np.testing.assert_allclose(sp["p_a"] + np.einsum("nij,nj->ni", sp["r_a"], up), p_e, atol=1e-9)
    np.testing.assert_allclose(sp["r_a"] @ r_ae, r_e, atol=1e-12)
    return {
        "p_a": sp["p_a"],
        "r_a": sp["r_a"],
        "q_tri": sp["q_tri"],
        "p_e": p_e,
        "r_e": r_e,
        "p_tool": p_tool,
    }


def _vee(m: np.ndarray) -> np.ndarray:
    """The vector of the skew part of 3x3 matrices (..., 3, 3)."""
    k = 0.5 * (m - np.swapaxes(m, -1, -2))
    return np.stack([k[..., 2, 1], k[..., 0, 2], k[..., 1, 0]], axis=-1)


def _tripod_twist(geo, r_a: np.ndarray, q_tri: np.ndarray) -> np.ndarray:
    """J_E (N, 6, 3): velocity of E's centre and angular velocity (base axes) per unit rate of
    (z_T, alpha_T, beta_T), A held still: derivatives of E's frame in q_T by complex steps
    (exact to rounding)."""
    n = len(q_tri)
    out = np.empty((n, 6, 3))
    step = 1e-30
    _, r_mid = _e_frame_in_a(geo, q_tri)
    for j in range(3):
        dq = np.zeros(3, dtype=complex)
        dq[j] = 1j * step
        up, r = _e_frame_in_a(geo, q_tri + dq)
        out[:, :3, j] = np.einsum("nij,nj->ni", r_a, up.imag / step)
        r_dot = r_a @ (r.imag / step)
        out[:, 3:, j] = _vee(r_dot @ np.swapaxes(r_a @ r_mid, -1, -2))
    return out


_KEYS = {"A": ("p_a", "r_a"), "E": ("p_e", "r_e")}


def _forces(robot, load, poses, deltas, mid, rates) -> np.ndarray:
    """Leg forces (M, 9) from the frames at the poses (``mid``, :func:`frames`) and each
    frame's rates ``rates[frame] = (p'', R', R'')`` (time derivatives; None: held still)."""
    m = len(poses)
    g = np.asarray(load.gravity, dtype=float)
    wrench = {}
    for frame, (centre_key, rot_key) in _KEYS.items():
        p, r = mid[centre_key], mid[rot_key]
        if rates is None:
            acc_p, r_dot, r_ddot = np.zeros((m, 3)), np.zeros((m, 3, 3)), np.zeros((m, 3, 3))
        else:
            acc_p, r_dot, r_ddot = rates[frame]
        r_t = np.swapaxes(r, -1, -2)
        w = _vee(r_dot @ r_t)  # R' R^T is skew
        w_dot = _vee(r_ddot @ r_t)  # (R' R^T)' = R'' R^T + R' R'^T, the last term symmetric
        force, moment = np.zeros((m, 3)), np.zeros((m, 3))
        for body in load.bodies:
            if body.frame != frame:
                continue
            c = p + r @ body.com
            acc = acc_p + r_ddot @ body.com  # c'' = p'' + R'' com
            inertia = r @ body.inertia @ r_t  # base axes
            f_body = 1e-3 * body.mass * (acc - g)
            iw = np.einsum("nij,nj->ni", inertia, w)
            spin = np.einsum("nij,nj->ni", inertia, w_dot) + np.cross(w, iw)
            force += f_body
            moment += 1e-3 * spin + np.cross(c - p, f_body)
        wrench[frame] = (force, moment)
    f_e, m_e = wrench["E"]
    f_ext, m_ext = np.asarray(load.wrench[:3], float), np.asarray(load.wrench[3:], float)
    f_e = f_e - f_ext
    m_e = m_e - (m_ext + np.cross(mid["p_tool"] - mid["p_e"], f_ext))
    f_a, m_a = wrench["A"]
    w_a = np.concatenate([f_a + f_e, m_a + m_e + np.cross(mid["p_e"] - mid["p_a"], f_e)], axis=1)
    w_e = np.concatenate([f_e, m_e], axis=1)
    h_mat = robot.hexapod_matrix(poses, deltas)
    j_t = robot.tripod_jacobian(poses, deltas)
    j_e = _tripod_twist(robot.geometry, mid["r_a"], mid["q_tri"])
    f_hex = np.linalg.solve(h_mat, w_a[:, :, None])[:, :, 0]
    rhs = np.einsum("nij,ni->nj", j_e, w_e)  # J_E^T W_E
    f_tri = np.linalg.solve(np.swapaxes(j_t, 1, 2), rhs[:, :, None])[:, :, 0]
    return np.concatenate([f_hex, f_tri], axis=1)


def hand_forces(robot, load, motion, t, h=1e-3) -> np.ndarray:
    """Leg forces (M, 9), N, of ``load`` moving along ``motion`` at times ``t`` (M,).

    ``motion(times) -> (poses (M, 6), deltas (M, 3))``, called with arrays shaped as ``t``;
    the frames' rates come from central differences of step ``h`` (s; a scalar or one per
    time) of the frames at ``t`` and ``t +- h`` (h = inf: the load held still).
    """
    t = np.asarray(t, dtype=float)
    poses, deltas = (np.asarray(x, dtype=float) for x in motion(t))
    mid = frames(robot, poses, deltas)
    if not np.all(np.isfinite(h)):
        return _forces(robot, load, poses, deltas, mid, None)
    h = np.broadcast_to(np.asarray(h, dtype=float), t.shape)
    plus = frames(robot, *(np.asarray(x, float) for x in motion(t + h)))
    minus = frames(robot, *(np.asarray(x, float) for x in motion(t - h)))
    h1, h3 = h[:, None], h[:, None, None]
    rates = {}
    for frame, (pk, rk) in _KEYS.items():
        acc = (plus[pk] - 2 * mid[pk] + minus[pk]) / h1**2
        r_dot = (plus[rk] - minus[rk]) / (2 * h3)
        r_ddot = (plus[rk] - 2 * mid[rk] + minus[rk]) / h3**2
        rates[frame] = (acc, r_dot, r_ddot)
    return _forces(robot, load, poses, deltas, mid, rates)


def _stencil_weights(offsets: np.ndarray) -> np.ndarray:
    """Weights (3, K) of the value, first and second derivative at 0 from values at
    ``offsets`` (K,) (in units of the step): the Lagrange polynomial through them."""
    k = len(offsets)
    vander = np.vander(offsets, k, increasing=True).T  # row j: offsets**j
    out = np.zeros((3, k))
    for d, fact in ((0, 1.0), (1, 1.0), (2, 2.0)):
        rhs = np.zeros(k)
        rhs[d] = fact
        out[d] = np.linalg.solve(vander, rhs)
    return out


def path_forces(robot, load, curve, u, sd, sdd, du: float = 1e-3) -> np.ndarray:
    """Leg forces (M, 9), N, of ``load`` moving along a path ``curve(u) -> (poses, deltas)``
    at parameters ``u`` with ``u' = sd`` and ``u'' = sdd`` (1/s, 1/s^2): each frame's
    derivatives in u by a five-point stencil of step ``du`` kept inside [0, 1] (shifted at the
    ends), then ``p'' = p_u u'' + p_uu u'^2``, ``R' = R_u u'``, ``R'' = R_u u'' + R_uu
    u'^2``."""
    u = np.asarray(u, dtype=float)
    sd, sdd = np.asarray(sd, dtype=float), np.asarray(sdd, dtype=float)
    poses, deltas = (np.asarray(x, dtype=float) for x in curve(u))
    mid = frames(robot, poses, deltas)
    centre = np.clip(u, 2 * du, 1 - 2 * du)
    nodes = centre[:, None] + du * np.arange(-2, 3)[None, :]  # (M, 5), inside [0, 1]
    at = [frames(robot, *(np.asarray(x, float) for x in curve(nodes[:, k]))) for k in range(5)]
    weights = np.stack([_stencil_weights((nodes[i] - u[i]) / du) for i in range(len(u))])
    rates = {}
    for frame, (pk, rk) in _KEYS.items():
        p = np.stack([a[pk] for a in at], axis=1)  # (M, 5, 3)
        r = np.stack([a[rk] for a in at], axis=1)  # (M, 5, 3, 3)
        p_u = np.einsum("mk,mkj->mj", weights[:, 1], p) / du
        p_uu = np.einsum("mk,mkj->mj", weights[:, 2], p) / du**2
        r_u = np.einsum("mk,mkij->mij", weights[:, 1], r) / du
        r_uu = np.einsum("mk,mkij->mij", weights[:, 2], r) / du**2
        s1, s2 = sd[:, None], sdd[:, None]
        acc = p_u * s2 + p_uu * s1**2
        r_dot = r_u * s1[:, :, None]
        r_ddot = r_u * s2[:, :, None] + r_uu * (s1**2)[:, :, None]
        rates[frame] = (acc, r_dot, r_ddot)
    return _forces(robot, load, poses, deltas, mid, rates)


def static_forces(robot, load, poses, deltas) -> np.ndarray:
    """Leg forces (N, 9), N, holding ``load`` still at poses (N, 6) split by deltas (N, 3)."""
    poses = np.atleast_2d(np.asarray(poses, dtype=float))
    d = np.asarray(deltas, dtype=float)
    d = d[:, None] if d.ndim == 1 else d
    deltas = np.array(np.broadcast_to(d, (len(poses), 3)))
    return _forces(robot, load, poses, deltas, frames(robot, poses, deltas), None)
