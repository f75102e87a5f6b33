"""The margins' bounds over a batch of intervals of u, for the proof over every u of a path
(:func:`hybrid_opt.certify._path_proof.prove_path`).

For each interval U of u, with midpoint m and radius r, every quantity g (a leg in mm, a
determinant ratio, an offset component in mm) is bounded by the centred form ``g(m) + g'(U)
[-r, r]`` intersected with the plain enclosure ``g(U)``; the bounds at the midpoints tell a
proven violation from a failure to prove.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hybrid_opt.certify._extra_rows import extra_rows
from hybrid_opt.certify._margins import (
    _HEX,
    _TRI,
    _centred,
    _Limits,
    _margins,
    _raw,
    kinematics_enclosure,
)
from hybrid_opt.kinematics import (
    DUAL_OPS,
    Dual,
    Interval,
    down,
    intersect_lower,
    intersect_upper,
    up,
)
from hybrid_opt.paths import PathEnclosure

__all__: list[str] = []  # the path proof's own helpers, nothing public


def _path_inputs(box, scalar_delta: bool) -> list:
    """Model inputs from a PathBox: 6 pose and 3 delta Intervals (M,) (contiguous columns;
    for a scalar Delta one object three times, the same quantity)."""
    lo = np.ascontiguousarray(box.q.lo.T)
    hi = np.ascontiguousarray(box.q.hi.T)
    comps = [_raw(lo[k], hi[k]) for k in range(9)]
    if scalar_delta:
        comps[7] = comps[8] = comps[6]
    return comps


def _path_duals(box, scalar_delta: bool) -> list:
    """Dual model inputs (value and u-derivative, p = 1) from a PathBox."""
    lo, hi = box.q.lo.T, box.q.hi.T
    dlo, dhi = box.dq.lo.T, box.dq.hi.T
    comps = [
        Dual(
            _raw(np.ascontiguousarray(lo[k]), np.ascontiguousarray(hi[k])),
            _raw(np.ascontiguousarray(dlo[k])[:, None], np.ascontiguousarray(dhi[k])[:, None]),
        )
        for k in range(9 if not scalar_delta else 7)
    ]
    if scalar_delta:
        comps += [comps[6], comps[6]]
    return comps


def _offset_bounds(point: Interval, box: Interval, dbox: Interval, radius: np.ndarray):
    """Upper bound of |offset| over the boxes (centred form per component, intersected with
    the plain one) and lower bound of |offset| at the points, mm, shape (M,)."""
    total_up = np.zeros(point.lo.shape[0])
    total_dn = np.zeros(point.lo.shape[0])
    for k in range(3):
        pk = point[:, k]
        spread = up(dbox[:, k].mag() * radius)
        lo = intersect_lower(down(pk.lo - spread), box[:, k].lo)
        hi = intersect_upper(up(pk.hi + spread), box[:, k].hi)
        mag = np.maximum(np.abs(lo), np.abs(hi))
        total_up = up(total_up + up(mag * mag))
        mig = np.where((pk.lo <= 0) & (pk.hi >= 0), 0.0, np.minimum(np.abs(pk.lo), np.abs(pk.hi)))
        total_dn = np.maximum(down(total_dn + down(mig * mig)), 0.0)
    return up(np.sqrt(total_up)), np.maximum(down(np.sqrt(total_dn)), 0.0)


@dataclass
class _Batch:
    """Bounds of one batch of intervals of u (arrays over the batch)."""

    lower: np.ndarray  # (21, M) or (39, M) lower bounds of the margins over the intervals
    upper_mid: np.ndarray  # (21 or 39, M) upper bounds of the margins at the midpoints
    rh_lo: np.ndarray  # (M,) lower bound of det_hex_ratio over the interval
    rt_lo: np.ndarray
    rh_hi_mid: np.ndarray  # (M,) upper bound of det_hex_ratio at the midpoint
    rt_hi_mid: np.ndarray
    mid: np.ndarray


def _evaluate_path(robot, path: PathEnclosure, limits: _Limits, a, b) -> _Batch:
    mid = 0.5 * a + 0.5 * b
    mid = np.minimum(np.maximum(mid, a), b)
    radius = up(np.maximum(mid - a, b - mid))
    pbox = path.enclose(mid, mid)
    ubox = path.enclose(a, b)
    comps = _path_inputs(pbox, path.scalar_delta)
    kin_p, legs_p, rh_p, rt_p = kinematics_enclosure(robot, tuple(comps[:6]), tuple(comps[6:]))
    duals = _path_duals(ubox, path.scalar_delta)
    kin_d, legs_d, rh_d, rt_d = kinematics_enclosure(
        robot, tuple(duals[:6]), tuple(duals[6:]), DUAL_OPS
    )
    r = radius[:, None]
    legs = _centred(legs_p, legs_d, r)
    rh = _centred(rh_p, rh_d, r)
    rt = _centred(rt_p, rt_d, r)
    m_box = _margins(legs, rh, rt, limits)
    m_pt = _margins(legs_p, rh_p, rt_p, limits)
    off_up, off_dn_mid = _offset_bounds(pbox.offset, ubox.offset, ubox.doffset, radius)
    if np.isfinite(limits.max_offset):
        off_lower = down(limits.max_offset - off_up)
        off_upper_mid = up(limits.max_offset - off_dn_mid)
    else:  # no bound on the offset
        off_lower = off_upper_mid = np.full(len(a), np.inf)
    lower = [m_box.lo, off_lower[None]]
    upper_mid = [m_pt.hi, off_upper_mid[None]]
    if limits.groups():  # forces, joint angles, clearance: where their data are given
        x_lower, x_upper = extra_rows(robot, limits, comps, duals, kin_p, kin_d, r)
        lower.append(x_lower)
        upper_mid.append(x_upper)
    return _Batch(
        lower=np.vstack(lower),
        upper_mid=np.vstack(upper_mid),
        rh_lo=rh.lo,
        rt_lo=rt.lo,
        rh_hi_mid=rh_p.hi,
        rt_hi_mid=rt_p.hi,
        mid=mid,
    )


def _failing(batch: _Batch) -> np.ndarray:
    """(21, M) rows whose margin is not proven >= 0 (ratio rows: or ratio not proven > 0);
    ``nan`` bounds (no information) fail."""
    fail = ~(batch.lower >= 0.0)
    fail[_HEX] |= ~(batch.rh_lo > 0.0)
    fail[_TRI] |= ~(batch.rt_lo > 0.0)
    return fail


def _broken_mid(batch: _Batch) -> np.ndarray:
    """(21, M) rows proven broken at the midpoint (upper bound < 0; ratio <= 0)."""
    broken = batch.upper_mid < 0.0
    broken[_HEX] |= batch.rh_hi_mid <= 0.0
    broken[_TRI] |= batch.rt_hi_mid <= 0.0
    return broken
