"""Joint angles and leg clearance, written once on the model's back-ends (docs/model.md,
"Joint angles and leg clearance").

**Joint angles.** The angle theta of a joint is the angle between its leg's direction and
the same leg's direction at home, both seen from the body that carries the joint: the
hexapod's base joints in the base frame, its platform joints and the tripod's lower joints
in A's frame, the tripod's upper joints in E's frame. 18 angles, in the order of
:data:`JOINT_NAMES`. The condition ``theta <= max_angle`` is written
``cos(theta) >= cos(max_angle)``, with ``cos(theta)`` the dot product of two unit vectors:
smooth (the NLP) and an interval enclosure by plain interval arithmetic (the proofs).

**Leg clearance.** The axis of a leg is the segment between its two joint centres; the
distance between two legs' axes is the minimum of ``f(s, t) = |w + s u - t v|^2`` over the
square ``0 <= s, t <= 1``, for legs ``P(s) = p + s u`` and ``Q(t) = q + t v`` and
``w = p - q``. 18 pairs (15 of the hexapod, 3 of the tripod), in the order of
:data:`PAIRS`. f is a convex quadratic, so its minimum over the square lies at the
unconstrained critical point (when that lies in the square) or on one of the four edges,
and each edge's minimum at its own critical point or at a corner. Two forms use this:

- :func:`pair_distances_sq` (numpy, CasADi): the smallest of five values of f, each at a
  point of the square: the critical point (the parameter s of the closest points of the
  two lines, clipped to [0, 1], and the best t for it, clipped) and the four edges' closest
  points (the best parameter of a point against a segment, clipped). Exact in real
  arithmetic (every value is f at a point of the square, and the minimiser is one of the
  five); never below the true value beyond the rounding of the last sum of squares, also for
  parallel and nearly parallel legs. The squared distance is continuously differentiable in
  the legs' endpoints wherever the legs are not parallel (the minimiser is unique, and the
  derivative is f's own at the minimiser, Danskin's theorem); at each of the five points
  every parameter is either stationary or held at a bound, so the derivative of the
  selected branch is that derivative: the NLP's constraint ``distance^2 >= d_min^2`` is
  C^1, with its second derivatives jumping where the closest points move between the
  interior and an end of a leg.
- :func:`pair_distance_enclosure` (intervals, interval duals): over a box of poses, the
  lower bound is the smallest lower bound of the nine candidates that may lie in the square
  (the lines' distance ``(w . (u x v))^2 / |u x v|^2``, the four points-to-lines distances
  ``|r x v|^2 / |v|^2``, the four corners), a candidate being dropped only where its
  critical parameter is proven outside [0, 1] over the whole box; the upper bound is the
  smallest upper bound of the candidates proven inside (the corners always). Sound, since
  the minimum is one of the candidates that lie in the square, each with its value; tight
  on point intervals. On duals the derivative is the enclosure of ``2 r . r'`` over the
  whole square (``r = w + s u - t v``): the minimum over the square of functions of the
  path parameter changes no faster than the fastest of them, so the centred form of the
  proofs stays sound where the closest points switch.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from hybrid_opt.kinematics._elementary import sqrt
from hybrid_opt.kinematics._intervals import Dual, Interval, _new, concatenate
from hybrid_opt.kinematics._model import (
    NUMPY_OPS,
    Geometry,
    Kinematics,
    Ops,
    _cross,
    _dot,
    _matvec,
    _minus,
    _mul,
    _plus,
    _sub,
    _transpose,
    hexapod_leg_vectors,
    inverse_kinematics,
    tripod_leg_vectors,
)

__all__ = [
    "JOINT_LEGS",
    "JOINT_NAMES",
    "NUMPY_SELECT",
    "PAIRS",
    "HomeDirections",
    "Select",
    "home_directions",
    "joint_angle_cosines",
    "joint_directions",
    "pair_distance_enclosure",
    "pair_distances_sq",
    "pair_vectors",
    "segment_distance_sq",
    "segment_enclosure_sq",
]

#: the 18 joints of the angle condition, in the order of every (.., 18) angle array: the
#: hexapod's base and platform joints of legs 1-6, the tripod's lower and upper joints of
#: legs 7-9 (the number is the leg's)
JOINT_NAMES = (
    *(f"hexapod base {k}" for k in range(1, 7)),
    *(f"hexapod platform {k}" for k in range(1, 7)),
    *(f"tripod lower {k}" for k in range(7, 10)),
    *(f"tripod upper {k}" for k in range(7, 10)),
)

#: the leg (1-9) of each joint of :data:`JOINT_NAMES`
JOINT_LEGS = (*range(1, 7), *range(1, 7), *range(7, 10), *range(7, 10))

_HEX_PAIRS = tuple((i, j) for i in range(1, 7) for j in range(i + 1, 7))
_TRI_PAIRS = ((7, 8), (7, 9), (8, 9))

#: the 18 leg pairs of the clearance condition (legs 1-9), in the order of every (.., 18)
#: distance array: the 15 hexapod pairs, then the 3 tripod pairs, each (i, j) with i < j
PAIRS = _HEX_PAIRS + _TRI_PAIRS

Scalar = Any


@dataclass(frozen=True)
class Select:
    """The branching functions of a back-end that evaluates exactly (numpy, CasADi).

    ``where(cond, a, b)`` picks elementwise; ``clip01(x)`` clips to [0, 1]; ``minimum(a, b)``
    is the elementwise smaller.
    """

    where: Callable
    clip01: Callable
    minimum: Callable


NUMPY_SELECT = Select(where=np.where, clip01=lambda x: np.clip(x, 0.0, 1.0), minimum=np.minimum)


# --- joint angles ---------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class HomeDirections:
    """The legs' unit directions at home, each in the frame of the body carrying the joint.

    Attributes
    ----------
    hex_base : np.ndarray, shape (6, 3)
        Legs 1-6 in the base frame (from ``b_i`` towards ``a_i``).
    hex_platform : np.ndarray, shape (6, 3)
        Legs 1-6 in A's frame.
    tri_lower : np.ndarray, shape (3, 3)
        Legs 7-9 in A's frame (from ``c_j`` towards ``e_j``).
    tri_upper : np.ndarray, shape (3, 3)
        Legs 7-9 in E's frame.
    """

    hex_base: np.ndarray
    hex_platform: np.ndarray
    tri_lower: np.ndarray
    tri_upper: np.ndarray


def _frozen(rows) -> np.ndarray:
    out = np.array(rows, dtype=float)
    out.setflags(write=False)
    return out


def home_directions(geo: Geometry) -> HomeDirections:
    """The legs' directions at home (pose 0), computed by the model in numpy.

    Home is the same pose for every Delta: at pose 0 the tripod's share ``q_T = (1 - Delta)
    0`` is 0, so platform A sits at ``(0, 0, h_hex)`` unrotated whatever Delta is; the
    directions are taken at Delta 0.
    """
    zero = np.zeros(1)
    kin = inverse_kinematics(NUMPY_OPS, geo, (zero,) * 6, (zero,) * 3)
    dirs = joint_directions(NUMPY_OPS, geo, kin)
    groups = []
    for vec, m in zip(dirs, (6, 6, 3, 3), strict=True):
        groups.append(
            _frozen([np.broadcast_to(np.asarray(c, dtype=float), (m, 1))[:, 0] for c in vec]).T
        )
    return HomeDirections(*groups)


def joint_directions(ops: Ops, geo: Geometry, kin: Kinematics) -> tuple:
    """The legs' unit directions, each in the frame of the body carrying the joint.

    Parameters
    ----------
    ops : Ops
        The back-end (numpy, CasADi, intervals, interval duals).
    geo : Geometry
    kin : Kinematics
        :func:`~hybrid_opt.kinematics._model.inverse_kinematics` of the poses.

    Returns
    -------
    tuple of four vectors (three components each)
        Hexapod base joints (base frame; each component over the six legs), hexapod platform
        joints (A's frame), tripod lower joints (A's frame; over the three legs), tripod
        upper joints (E's frame). Dimensionless, unit length.
    """
    sp = kin.split
    s = tuple(kin.hex_rows[:3])  # L_i / l_i, base frame
    platform = _matvec(_transpose(sp.r_a), s)
    v = (
        kin.tri_vectors
        if kin.tri_vectors is not None
        else tripod_leg_vectors(ops, geo, sp.q_tri)[0]
    )
    inv = 1.0 / kin.tri_legs
    lower = (v[0] * inv, v[1] * inv, v[2] * inv)
    upper = _matvec(_transpose(sp.r_ae), lower)
    return s, platform, lower, upper


def joint_angle_cosines(ops: Ops, geo: Geometry, kin: Kinematics, home: HomeDirections) -> tuple:
    """``cos(theta)`` of the 18 joints: each leg's direction against its home direction.

    Parameters
    ----------
    ops : Ops
        The back-end (numpy, CasADi, intervals, interval duals).
    geo : Geometry
    kin : Kinematics
        :func:`~hybrid_opt.kinematics._model.inverse_kinematics` of the poses.
    home : HomeDirections
        :func:`home_directions` of ``geo``.

    Returns
    -------
    tuple of four scalars
        Hexapod base (over its six legs), hexapod platform (six), tripod lower (three),
        tripod upper (three): dimensionless, 1 at home; the joint condition is ``cos(theta)
        >= cos(max_angle)``. On intervals an enclosure (it may reach slightly above 1).
    """
    dirs = joint_directions(ops, geo, kin)
    homes = (home.hex_base, home.hex_platform, home.tri_lower, home.tri_upper)
    return tuple(_dot(d, ops.joints(h)) for d, h in zip(dirs, homes, strict=True))


# --- leg pairs ------------------------------------------------------------------------------


def _take(x: Scalar, idx: list) -> Scalar:
    """The legs ``idx`` (0-based) of a quantity over legs (a float constant stays one)."""
    return x if isinstance(x, float) else x[idx]


def pair_vectors(ops: Ops, geo: Geometry, kin: Kinematics) -> tuple:
    """The two legs of every pair as segments ``P(s) = p + s u``, ``Q(t) = q + t v``.

    Returns
    -------
    hexapod, tripod : tuple of three vectors ``(w, u, v)``
        ``w = p - q`` (a constant: the two legs' lower joints, ``b_i - b_j`` or ``c_i -
        c_j``), ``u`` and ``v`` the two leg vectors, mm: hexapod pairs in the base frame
        (each component over the 15 pairs), tripod pairs in A's frame (over the 3).
    """
    sp = kin.split
    hex_vec = kin.hex_vectors
    if hex_vec is None:
        hex_vec = hexapod_leg_vectors(ops, geo, sp.p_a, sp.r_a)[0]
    tri_vec = kin.tri_vectors
    if tri_vec is None:
        tri_vec = tripod_leg_vectors(ops, geo, sp.q_tri)[0]
    out = []
    for pairs, first, vec, lower in (
        (_HEX_PAIRS, 1, hex_vec, geo.base_joints),
        (_TRI_PAIRS, 7, tri_vec, geo.lower_joints),
    ):
        i = [p[0] - first for p in pairs]
        j = [p[1] - first for p in pairs]
        w = ops.joints(np.asarray(lower, dtype=float)[i] - np.asarray(lower, dtype=float)[j])
        u = tuple(_take(c, i) for c in vec)
        v = tuple(_take(c, j) for c in vec)
        out.append((w, u, v))
    return out[0], out[1]


def _point(w, u, v, s, t) -> tuple:
    """``w + s u - t v``; ``s`` and ``t`` may be the floats 0.0 and 1.0."""
    return tuple(_minus(_plus(w[k], _mul(s, u[k])), _mul(t, v[k])) for k in range(3))


def _ratio01(sel: Select, num, den):
    """``num / den`` clipped to [0, 1]; 0 where ``den`` is not positive."""
    pos = den > 0.0
    return sel.where(pos, sel.clip01(num / sel.where(pos, den, 1.0)), 0.0)


def segment_distance_sq(sel: Select, w: tuple, u: tuple, v: tuple):
    """The squared distance (mm^2) of segments ``p + s u`` and ``q + t v``, ``w = p - q``.

    The smallest of f at five points of the square (module docstring): the lines' closest
    points with s clipped to [0, 1] and t the best for it, clipped; each edge's closest
    point. Components are numpy arrays (or floats) broadcasting together, or CasADi
    expressions with :data:`~hybrid_opt.kinematics._symbolic.CASADI_SELECT`.
    """
    a, b, c = _dot(u, u), _dot(u, v), _dot(v, v)
    d, e = _dot(u, w), _dot(v, w)
    n = _cross(u, v)
    den = _dot(n, n)  # |u x v|^2 = a c - b^2, >= 0 as computed
    s0 = _ratio01(sel, b * e - c * d, den)
    t0 = _ratio01(sel, b * s0 + e, c)
    points = (
        (s0, t0),
        (0.0, _ratio01(sel, e, c)),
        (1.0, _ratio01(sel, e + b, c)),
        (_ratio01(sel, -d, a), 0.0),
        (_ratio01(sel, b - d, a), 1.0),
    )
    best = None
    for s, t in points:
        r = _point(w, u, v, s, t)
        val = _dot(r, r)
        best = val if best is None else sel.minimum(best, val)
    return best


def pair_distances_sq(ops: Ops, sel: Select, geo: Geometry, kin: Kinematics) -> tuple:
    """The squared axis distances (mm^2) of the hexapod's 15 and the tripod's 3 leg pairs.

    Returns
    -------
    hexapod, tripod
        Each over its pairs (numpy (15, N) and (3, N); CasADi 15x1 and 3x1), in the order
        of :data:`PAIRS`.
    """
    hexapod, tripod = pair_vectors(ops, geo, kin)
    return segment_distance_sq(sel, *hexapod), segment_distance_sq(sel, *tripod)


# --- the enclosure on intervals -------------------------------------------------------------


def _interval_of(x) -> Interval:
    if isinstance(x, Interval):
        return x
    return Interval.point(np.asarray(x, dtype=float))


def _below(x: Interval) -> np.ndarray:
    """Where ``x < 0`` for every point of the box."""
    return x.hi < 0.0


def _above(x: Interval) -> np.ndarray:
    """Where ``x > 0`` for every point of the box."""
    return x.lo > 0.0


def _clip01(x: Interval) -> tuple[np.ndarray, np.ndarray]:
    """Bounds of ``x`` clipped to [0, 1]; a ``nan`` bound gives the whole of [0, 1]."""
    lo = np.fmin(np.fmax(x.lo, 0.0), 1.0)
    hi = np.fmax(np.fmin(x.hi, 1.0), 0.0)
    return lo, np.maximum(hi, lo)


def segment_enclosure_sq(w: tuple, u: tuple, v: tuple) -> Interval:
    """An enclosure of the squared distance (mm^2) of segments ``p + s u`` and ``q + t v``
    over boxes (``w = p - q``; components Intervals, arrays or floats).

    The lower bound is the smallest lower bound of the candidates that may lie in the square;
    the upper bound the smallest upper bound of those proven to (module docstring). A
    ``nan`` bound of a candidate counts as no information (0 below, nothing above).
    """
    return _enclosure(w, u, v)[0]


def _enclosure(w: tuple, u: tuple, v: tuple) -> tuple:
    """:func:`segment_enclosure_sq` and the ranges ``(s_lo, s_hi, t_lo, t_hi)`` of the
    parameters of every candidate that may be the minimiser over the box (those that may lie
    in the square with a lower bound at most the minimum's upper bound)."""
    w = tuple(_interval_of(x) for x in w)
    u = tuple(_interval_of(x) for x in u)
    v = tuple(_interval_of(x) for x in v)
    a, b, c = _dot(u, u), _dot(u, v), _dot(v, v)
    d, e = _dot(u, w), _dot(v, w)
    n = _cross(u, v)
    den = _dot(n, n)
    wn = _dot(w, n)
    zero, one = (np.zeros(1), np.zeros(1)), (np.ones(1), np.ones(1))
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        candidates = []  # (value, may lie in the square, surely does, s range, t range)
        # the lines' closest points, in the square where 0 <= (be - cd)/den, (ae - bd)/den <= 1
        num_s, num_t = b * e - c * d, a * e - b * d
        regular = den.lo > 0.0
        out_s = _below(num_s) | _above(num_s - den)
        out_t = _below(num_t) | _above(num_t - den)
        in_s = (num_s.lo >= 0.0) & ((num_s - den).hi <= 0.0)
        in_t = (num_t.lo >= 0.0) & ((num_t - den).hi <= 0.0)
        candidates.append(
            (
                wn * wn / den,
                ~(regular & (out_s | out_t)),
                regular & in_s & in_t,
                _clip01(num_s / den),
                _clip01(num_t / den),
            )
        )
        # a segment's end against the other segment's line, in the square where the
        # parameter num / den of the foot lies in [0, 1]
        w_u = tuple(w[k] + u[k] for k in range(3))  # p + u - q
        v_w = tuple(v[k] - w[k] for k in range(3))  # q + v - p
        for r, axis, num, den_e, end in (
            (w, v, e, c, "s0"),
            (w_u, v, e + b, c, "s1"),
            (w, u, -d, a, "t0"),
            (v_w, u, b - d, a, "t1"),
        ):
            x = _cross(r, axis)
            out = _below(num) | _above(num - den_e)
            inside = (num.lo >= 0.0) & ((num - den_e).hi <= 0.0)
            foot = _clip01(num / den_e)
            fixed = zero if end[1] == "0" else one
            s_range, t_range = (fixed, foot) if end[0] == "s" else (foot, fixed)
            candidates.append((_dot(x, x) / den_e, ~out, inside, s_range, t_range))
        # the corners
        for r, s_range, t_range in (
            (w, zero, zero),
            (w_u, one, zero),
            (_sub(w, v), zero, one),
            (_sub(w_u, v), one, one),
        ):
            sq = _dot(r, r)
            always = np.ones(sq.shape, dtype=bool)
            candidates.append((sq, always, always, s_range, t_range))
        shape = np.broadcast_shapes(*(cand[0].shape for cand in candidates))
        lo = np.full(shape, np.inf)
        hi = np.full(shape, np.inf)
        lows = []
        for cand, may, sure, _, _ in candidates:
            low = np.where(may, np.fmax(cand.lo, 0.0), np.inf)
            lows.append(low)
            lo = np.minimum(lo, low)
            hi = np.fmin(hi, np.where(sure, cand.hi, np.inf))
        hi = np.maximum(hi, lo)
        s_lo, s_hi = np.full(shape, np.inf), np.full(shape, -np.inf)
        t_lo, t_hi = np.full(shape, np.inf), np.full(shape, -np.inf)
        for low, (_, _, _, (sl, sh), (tl, th)) in zip(lows, candidates, strict=True):
            live = low <= hi
            s_lo = np.where(live, np.minimum(s_lo, sl), s_lo)
            s_hi = np.where(live, np.maximum(s_hi, sh), s_hi)
            t_lo = np.where(live, np.minimum(t_lo, tl), t_lo)
            t_hi = np.where(live, np.maximum(t_hi, th), t_hi)
        lost = ~((s_lo <= s_hi) & (t_lo <= t_hi))  # no live candidate (non-finite bounds)
        if np.any(lost):
            s_lo, t_lo = np.where(lost, 0.0, s_lo), np.where(lost, 0.0, t_lo)
            s_hi, t_hi = np.where(lost, 1.0, s_hi), np.where(lost, 1.0, t_hi)
    return _new(lo, hi), (s_lo, s_hi, t_lo, t_hi)


def _dual_sq(w: tuple, u: tuple, v: tuple) -> Dual:
    """The squared distance on duals: the value enclosure of :func:`segment_enclosure_sq`
    on the value parts, and the derivative enclosure of ``|w + s u - t v|^2`` with (s, t)
    over the parameter ranges of the possible minimisers (a bound of how fast the minimum
    over the square can change: the minimum's own derivative where it has one)."""
    value, (s_lo, s_hi, t_lo, t_hi) = _enclosure(
        w,
        tuple(x.val if isinstance(x, Dual) else x for x in u),
        tuple(x.val if isinstance(x, Dual) else x for x in v),
    )
    s, t = _new(s_lo, s_hi), _new(t_lo, t_hi)
    r = tuple(w[k] + s * u[k] - t * v[k] for k in range(3))
    sq = _dot(r, r)
    if not isinstance(sq, Dual):  # constant legs: no derivative
        return value
    return Dual(value, sq.der)


def pair_distance_enclosure(ops: Ops, geo: Geometry, kin: Kinematics):
    """Enclosures of the 18 axis distances (mm) over boxes of poses, in the order of
    :data:`PAIRS`.

    Parameters
    ----------
    ops : Ops
        :data:`~hybrid_opt.kinematics.INTERVAL_OPS` or :data:`~hybrid_opt.kinematics.DUAL_OPS`.
    geo : Geometry
    kin : Kinematics
        :func:`~hybrid_opt.kinematics._model.inverse_kinematics` on the same back-end.

    Returns
    -------
    Interval or Dual, shape (18, M)
        Lower bounds sound over each box (the clearance condition is proven where ``lo >=
        diameter + margins.clearance``), upper bounds too; tight on point intervals. On
        duals the derivative part bounds how fast each distance can change (module
        docstring): for the proofs' centred form.
    """
    parts = []
    for w, u, v in pair_vectors(ops, geo, kin):
        duals = any(isinstance(x, Dual) for x in (*u, *v))
        parts.append(_dual_sq(w, u, v) if duals else segment_enclosure_sq(w, u, v))
    return sqrt(concatenate(parts))
