"""The joint-angle and clearance margins of the proofs: their bounds over boxes of poses.

Rows (see :mod:`hybrid_opt.certify._margins`):

- ``joint_angle``: ``cos(theta_k) - cos(max_angle_k)`` for the 18 joints (dimensionless;
  >= 0 exactly when ``theta_k <= max_angle_k``), ``cos(theta)`` being the model's dot
  product of two unit vectors (:func:`~hybrid_opt.kinematics.joint_angle_cosines`);
- ``clearance``: ``distance_p - (diameter + margins.clearance)`` for the 18 leg pairs, mm.

**The distance's lower bound is a separating plane.** The pair's axes are the segments
``P(s) = p + s u`` and ``Q(t) = q + t v`` (``w = p - q``); ``P(s) - Q(t) = w + s u - t v``
ranges over the parallelogram with corners ``w``, ``w + u``, ``w - v``, ``w + u - v``, and
for any vector ``n`` the distance is at least ``min_corners(n . corner) / |n|`` (each point of
the parallelogram is a convex combination of its corners). The bound is exact when ``n`` is
the direction between the closest points (the supporting plane of the parallelogram nearest
the origin); ``n`` is taken so, in floats, at the midpoint of each box. Any ``n`` gives a
sound bound: only its tightness depends on it. The four projections are linear in the
model's quantities, so they are enclosed over a box like a leg's length (plain, or in the
centred form with the interval duals). The bound needs no smoothness: it holds where the
closest points jump between an end and the interior of a leg.

An upper bound at a point (for a proven violation) is ``|w + s* u - t* v|`` at the closest
parameters found in floats.
"""

from __future__ import annotations

import weakref

import numpy as np

from hybrid_opt.kinematics import (
    NUMPY_OPS,
    Dual,
    Interval,
    concatenate,
    down,
    home_directions,
    inverse_kinematics,
    joint_angle_cosines,
    pair_vectors,
    up,
)

__all__: list[str] = []  # the proofs' own helpers


#: per robot (its geometry is frozen), its home directions and its pairs' lower-joint
#: differences, computed once
_PER_ROBOT: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _constants(robot) -> dict:
    out = _PER_ROBOT.get(robot)
    if out is None:
        geo = robot.geometry
        out = _PER_ROBOT[robot] = {"home": home_directions(geo), "w": _lower_differences(geo)}
    return out


def joint_cosines(robot, kin, ops) -> Interval | Dual:
    """``cos(theta)`` of the 18 joints, (18, M), on intervals or duals."""
    parts = joint_angle_cosines(ops, robot.geometry, kin, _constants(robot)["home"])
    return concatenate(list(parts))


def cos_limits(limits: np.ndarray) -> np.ndarray:
    """Upper bounds of ``cos(max_angle)``, (18,) (two ulps above numpy's cosine, which is
    within one): a margin ``cos(theta) - cos_limit`` proven >= 0 proves ``theta <=
    max_angle``."""
    return up(up(np.cos(np.asarray(limits, dtype=float))))


def cos_limits_below(limits: np.ndarray) -> np.ndarray:
    """Lower bounds of ``cos(max_angle)``, (18,): for the margins' *upper* bounds (a margin
    ``cos(theta) - cos(max_angle)`` is below ``cos(theta).hi - cos_limits_below``), which
    prove a violation."""
    return down(down(np.cos(np.asarray(limits, dtype=float))))


def angle_reserve(cos_lower: np.ndarray, limits: np.ndarray) -> np.ndarray:
    """Lower bounds of ``max_angle - theta`` (rad) from lower bounds of ``cos(theta)``: theta
    is at most ``arccos(cos_lower)`` (rounded up twice: numpy's arccos is within an ulp)."""
    c = np.clip(np.nan_to_num(cos_lower, nan=-1.0), -1.0, 1.0)
    theta_up = np.minimum(up(up(np.arccos(c))), up(np.pi))  # float pi is below the real one
    return down(np.asarray(limits, dtype=float) - theta_up)


# --- clearance --------------------------------------------------------------------------------


def _pair_frames(ops, robot, kin):
    """``(w, u, v)`` of the 18 pairs: ``w`` the lower joints' difference (3 float arrays
    (18,)), ``u, v`` the two leg vectors (3 components (18, M)), mm: the hexapod's 15 pairs
    in the base frame, the tripod's 3 in A's frame."""
    hexa, tri = pair_vectors(ops, robot.geometry, kin)
    u = tuple(_join(hexa[1][k], tri[1][k]) for k in range(3))
    v = tuple(_join(hexa[2][k], tri[2][k]) for k in range(3))
    return _constants(robot)["w"], u, v


def _lower_differences(geo) -> tuple[np.ndarray, ...]:
    from hybrid_opt.kinematics import PAIRS

    base = np.asarray(geo.base_joints, dtype=float)
    lower = np.asarray(geo.lower_joints, dtype=float)
    rows = [base[i - 1] - base[j - 1] if j <= 6 else lower[i - 7] - lower[j - 7] for i, j in PAIRS]
    w = np.array(rows)
    return tuple(np.ascontiguousarray(w[:, k]) for k in range(3))


def _join(a, b):
    if isinstance(a, np.ndarray):
        return np.concatenate([a, b])
    return concatenate([a, b])


def closest_directions(robot, pose_mid: tuple, delta_mid: tuple) -> tuple[np.ndarray, ...]:
    """For each pair at each midpoint pose (floats, (M,) each), the vector ``n`` (3 arrays
    (18, M)) between the closest points of its two axes, and the closest parameters ``s*,
    t*`` (18, M). Where the axes meet (n = 0) n is the first axis (any n is sound)."""
    kin = inverse_kinematics(NUMPY_OPS, robot.geometry, pose_mid, delta_mid)
    w, u, v = _pair_frames(NUMPY_OPS, robot, kin)
    w = tuple(np.broadcast_to(c[:, None], u[0].shape) for c in w)
    s, t = _closest_params(w, u, v)
    n = tuple(w[k] + s * u[k] - t * v[k] for k in range(3))
    zero = (n[0] == 0) & (n[1] == 0) & (n[2] == 0)
    if np.any(zero):
        n = (np.where(zero, 1.0, n[0]), np.where(zero, 0.0, n[1]), np.where(zero, 0.0, n[2]))
    return n, s, t


def _closest_params(w, u, v):
    """The minimiser of ``|w + s u - t v|^2`` over the unit square, in floats: the smallest
    of the lines' clipped critical point and the four edges' best points."""

    def dot(a, b):
        return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]

    uu, vv, uv, wu, wv = dot(u, u), dot(v, v), dot(u, v), dot(w, u), dot(w, v)
    with np.errstate(divide="ignore", invalid="ignore"):
        den = uu * vv - uv * uv
        s0 = np.clip(np.where(den > 0, (uv * wv - vv * wu) / den, 0.0), 0.0, 1.0)
        t0 = np.clip(np.where(vv > 0, (wv + s0 * uv) / vv, 0.0), 0.0, 1.0)
        cands = [
            (s0, t0),
            (np.zeros_like(uu), np.clip(np.where(vv > 0, wv / vv, 0.0), 0.0, 1.0)),
            (np.ones_like(uu), np.clip(np.where(vv > 0, (wv + uv) / vv, 0.0), 0.0, 1.0)),
            (np.clip(np.where(uu > 0, -wu / uu, 0.0), 0.0, 1.0), np.zeros_like(uu)),
            (np.clip(np.where(uu > 0, (uv - wu) / uu, 0.0), 0.0, 1.0), np.ones_like(uu)),
        ]
    best_s, best_t, best_f = None, None, None
    for s, t in cands:
        r = tuple(w[k] + s * u[k] - t * v[k] for k in range(3))
        f = dot(r, r)
        if best_f is None:
            best_s, best_t, best_f = s, t, f
        else:
            better = f < best_f
            best_s = np.where(better, s, best_s)
            best_t = np.where(better, t, best_t)
            best_f = np.where(better, f, best_f)
    return best_s, best_t


def corner_projections(robot, kin, ops, n: tuple) -> list:
    """``n . corner`` of the four corners of each pair's parallelogram, each (18, M), on
    intervals or duals (``n``: float arrays (18, M)); the last, ``n . w``, an Interval on
    every back-end (it does not move)."""
    w, u, v = _pair_frames(ops, robot, kin)
    # n . w, rounded outward: the same Interval on every back-end (w is a constant)
    a = Interval.point(n[0]) * w[0][:, None]
    a = a + Interval.point(n[1]) * w[1][:, None] + Interval.point(n[2]) * w[2][:, None]
    b = u[0] * n[0] + u[1] * n[1] + u[2] * n[2]
    c = v[0] * n[0] + v[1] * n[1] + v[2] * n[2]
    return [b - c + a, b + a, -c + a, a]


def norm_up(n: tuple) -> np.ndarray:
    """Upper bounds of ``|n|``."""
    sq = up(up(up(n[0] * n[0]) + up(n[1] * n[1])) + up(n[2] * n[2]))
    return up(np.sqrt(sq))


def distance_lower(corners: list, n_up: np.ndarray) -> np.ndarray:
    """Lower bounds of the pairs' axis distances, mm (18, M), from enclosures of the corner
    projections (a nan bound, no information, gives 0)."""
    lo = corners[0].lo
    for c in corners[1:]:
        lo = np.minimum(lo, c.lo)
    lo = np.where(np.isnan(lo), 0.0, lo)
    return down(np.maximum(lo, 0.0) / n_up)


def distance_upper_at(robot, kin, s: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Upper bounds of the pairs' axis distances at points (``kin`` on point intervals), mm
    (18, M): ``|w + s u - t v|`` at the parameters ``s, t`` (18, M)."""
    from hybrid_opt.kinematics import INTERVAL_OPS

    w, u, v = _pair_frames(INTERVAL_OPS, robot, kin)
    total = None
    for k in range(3):
        r = u[k] * s - v[k] * t + w[k][:, None]
        sq = r * r
        total = sq if total is None else total + sq
    hi = np.where(np.isnan(total.hi), np.inf, total.hi)
    return up(np.sqrt(hi))


def distance_upper_over(robot, kin_p, kin_d, s, t, radius) -> np.ndarray:
    """Upper bounds of the pairs' axis distances over boxes, mm (18, M): ``|w + s u - t v|``
    at fixed parameters ``s, t`` (18, M) is at least the distance at every point of a box,
    and is enclosed over it in the centred form (``kin_p`` at the midpoints, ``kin_d`` the
    duals over the boxes, ``radius`` (M, d))."""
    from hybrid_opt.certify._margins import _centred
    from hybrid_opt.kinematics import DUAL_OPS, INTERVAL_OPS

    w, u_p, v_p = _pair_frames(INTERVAL_OPS, robot, kin_p)
    _, u_d, v_d = _pair_frames(DUAL_OPS, robot, kin_d)
    total = None
    for k in range(3):
        r_p = u_p[k] * s - v_p[k] * t + w[k][:, None]
        r_d = u_d[k] * s - v_d[k] * t + w[k][:, None]
        r = _centred(r_p, r_d, radius)
        sq = r * r
        total = sq if total is None else total + sq
    hi = np.where(np.isnan(total.hi), np.inf, total.hi)
    return up(np.sqrt(hi))
