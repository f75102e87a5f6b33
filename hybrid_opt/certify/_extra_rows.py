"""The optional margin rows of the proof for every u (forces, joint angles, clearance): their
bounds over a batch of intervals of u, plain first and centred where that is not enough.

Each group is first enclosed plainly over every interval: the model on the value parts of
the interval duals (enclosures of every quantity over the interval), with no derivatives.
Only the intervals where some row of some group is left unproven get the centred form
``g(m) + g'(U) [-r, r]`` (the model at the midpoints and on the duals, for those intervals
only). Both are enclosures, so the larger lower bound (the smaller upper one) is kept.
"""

from __future__ import annotations

import numpy as np

from hybrid_opt.certify._joint_rows import (
    closest_directions,
    corner_projections,
    cos_limits,
    cos_limits_below,
    distance_lower,
    distance_upper_at,
    joint_cosines,
    norm_up,
)
from hybrid_opt.certify._margins import (
    _centred,
    _force_margins,
    _Limits,
    _raw,
    force_enclosure,
    value_part,
)
from hybrid_opt.kinematics import DUAL_OPS, INTERVAL_OPS, Dual, down, up

__all__: list[str] = []  # the path proof's own helpers


def extra_rows(robot, limits: _Limits, comps: list, duals: list, kin_p, kin_d, radius: np.ndarray):
    """Lower bounds over the intervals and upper bounds at their midpoints (over the whole
    interval where the plain bound already proves the row) of the optional rows, in the
    order of :meth:`_Limits.groups`; ``(K, M)`` each (K = 18 per group present).

    Parameters
    ----------
    comps : list of 9 Interval, shape (M,)
        The path's pose and Delta at the midpoints (point intervals).
    duals : list of 9 Dual, shape (M,)
        The path's pose and Delta over the intervals, with their u-derivatives.
    kin_p, kin_d : Kinematics
        The model on ``comps`` and on ``duals`` (the intervals left unproven take their
        parts of both: nothing is evaluated twice).
    radius : np.ndarray, shape (M, 1)
        The intervals' radii in u.
    """
    groups = limits.groups()
    kin_v = kin_d.map_scalars(value_part)
    pose_v = tuple(value_part(d) for d in duals[:6])
    mid = [0.5 * c.lo + 0.5 * c.hi for c in comps]
    plain = {}
    if "force" in groups:
        plain["force"] = _force_margins(force_enclosure(robot, kin_v, pose_v, limits.load), limits)
    if "joint_angle" in groups:
        cosl = cos_limits(limits.joint_limits)[:, None]  # above cos(max): for lower bounds
        cosl_below = cos_limits_below(limits.joint_limits)[:, None]  # for upper bounds
        c = joint_cosines(robot, kin_v, INTERVAL_OPS)
        plain["joint_angle"] = (down(c.lo - cosl), up(c.hi - cosl_below))
    if "clearance" in groups:
        n, s_star, t_star = closest_directions(robot, tuple(mid[:6]), tuple(mid[6:]))
        n_up = norm_up(n)
        corners = corner_projections(robot, kin_v, INTERVAL_OPS, n)
        lo = down(distance_lower(corners, n_up) - limits.clearance)
        plain["clearance"] = (lo, np.full_like(lo, np.inf))
    order = list(groups)
    lower = np.vstack([plain[g][0] for g in order])
    upper = np.vstack([plain[g][1] for g in order])
    todo = np.flatnonzero(~np.all(lower >= 0.0, axis=0))
    if len(todo) == 0:
        return lower, upper
    sub_p, sub_d = _subset(comps, todo), _subset(duals, todo)
    m = len(comps[0].lo)
    kin_p = kin_p.map_scalars(lambda x: _take(x, todo, m))
    kin_s = kin_d.map_scalars(lambda x: _take(x, todo, m))
    r = radius[todo]
    refined_lo, refined_hi = [], []
    for g in order:
        if g == "force":
            f_p = force_enclosure(robot, kin_p, tuple(sub_p[:6]), limits.load)
            f_d = force_enclosure(robot, kin_s, tuple(sub_d[:6]), limits.load, DUAL_OPS)
            refined_lo.append(_force_margins(_centred(f_p, f_d, r), limits)[0])
            refined_hi.append(_force_margins(f_p, limits)[1])
        elif g == "joint_angle":
            c_p = joint_cosines(robot, kin_p, INTERVAL_OPS)
            c_d = joint_cosines(robot, kin_s, DUAL_OPS)
            refined_lo.append(down(_centred(c_p, c_d, r).lo - cosl))
            refined_hi.append(up(c_p.hi - cosl_below))
        else:
            n_sub = tuple(x[:, todo] for x in n)
            c_p = corner_projections(robot, kin_p, INTERVAL_OPS, n_sub)
            c_d = corner_projections(robot, kin_s, DUAL_OPS, n_sub)
            cen = [
                _centred(p, d, r) if isinstance(d, Dual) else p
                for p, d in zip(c_p, c_d, strict=True)
            ]
            refined_lo.append(down(distance_lower(cen, n_up[:, todo]) - limits.clearance))
            at = distance_upper_at(robot, kin_p, s_star[:, todo], t_star[:, todo])
            refined_hi.append(up(at - limits.clearance))
    # fmax/fmin: a nan bound is no information
    lower[:, todo] = np.fmax(lower[:, todo], np.vstack(refined_lo))
    upper[:, todo] = np.fmin(upper[:, todo], np.vstack(refined_hi))
    return lower, upper


def _take(x, idx: np.ndarray, m: int):
    """The intervals ``idx`` of a model quantity over the batch (its last axis of length
    ``m``; a dual's derivative has the parameter axis after it)."""
    if isinstance(x, Dual):
        return Dual(_take(x.val, idx, m), _raw(x.der.lo[..., idx, :], x.der.hi[..., idx, :]))
    if x.lo.shape[-1] != m or x.hi.shape[-1] != m:
        raise ValueError(f"a model quantity of shape {x.lo.shape} is not over the batch of {m}")
    return _raw(x.lo[..., idx], x.hi[..., idx])


def _subset(inputs: list, idx: np.ndarray) -> list:
    """The model inputs at the intervals ``idx``, one object per distinct input (a scalar
    Delta stays one quantity)."""
    seen: dict[int, object] = {}
    out = []
    for x in inputs:
        if id(x) not in seen:
            seen[id(x)] = x[idx]
        out.append(seen[id(x)])
    return out
