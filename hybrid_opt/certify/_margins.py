"""The margins of the singularity-free condition and the model's enclosure on intervals: what
the proof over u (:mod:`hybrid_opt.certify._path_proof`) and the proofs over Delta
(:mod:`hybrid_opt.certify._delta_set`, :mod:`hybrid_opt.certify._sign_proof`) both bound.

The model is the one definition (:func:`hybrid_opt.kinematics.inverse_kinematics`) evaluated
on intervals and interval duals, with outward rounding everywhere; ``det H`` is the model's
division-free Laplace expansion (an LU-based interval determinant breaks down as soon as a
pivot interval contains 0).

The singularity-free condition (docs/model.md, paper eq. 14 with margins) is that every *margin*
is >= 0:

- ``stroke``: ``l_k - lo_k`` and ``hi_k - l_k`` for the nine legs (mm; ``lo``/``hi`` are the
  leg limits with the stroke margin already applied);
- ``det_hex_ratio``: ``det_hex_ratio - eps_hex``; ``det_tri_ratio``: ``det_tri_ratio -
  eps_tri`` (and both ratios > 0, home's sign: implied by ``ratio >= eps`` when ``eps > 0``,
  proven separately when ``eps <= 0``);
- ``offset``: ``max_offset - |offset|`` (mm), for paths;
- ``force``, where the robot has force limits: ``cap_k - f_k`` and ``f_k + cap_k`` (N) for
  the nine legs' static forces under the problem's load, ``cap = (1 - margins.force) f_max``.
  The forces are the model's Cramer solve (:func:`~hybrid_opt.kinematics.static_leg_forces`)
  on intervals: numerators in the division-free determinant, divided by ``det H`` (or
  ``det J_T``) only where its enclosure excludes 0; elsewhere the bound is unbounded;
- ``joint_angle``, where the robot has joint limits: ``cos(theta_k) - cos(max_angle_k)``
  for the 18 joints; ``clearance``, where it has a leg diameter: ``distance_p - (diameter
  + margins.clearance)`` (mm) for the 18 leg pairs (:mod:`hybrid_opt.certify._joint_rows`).

A margin array has one row per margin (:func:`_row_name` names a row); the centred
(mean-value) form :func:`_centred` is how every proof bounds a quantity over a box.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hybrid_opt.errors import InputError
from hybrid_opt.kinematics import (
    INTERVAL_OPS,
    Dual,
    Interval,
    concatenate,
    down,
    intersect_lower,
    intersect_upper,
    inverse_kinematics,
    static_leg_forces,
    up,
)

__all__ = ["MEASURES", "force_enclosure", "kinematics_enclosure", "model_enclosure"]

#: the measures of the singularity-free condition, in the order of the margin arrays
MEASURES = (
    "stroke_min",
    "stroke_max",
    "det_hex_ratio",
    "det_tri_ratio",
    "offset",
    "force",
    "joint_angle",
    "clearance",
)

# rows of a margin array: 0-8 legs 1-9 above their lower limit, 9-17 below their upper limit,
# 18 det_hex_ratio - eps_hex, 19 det_tri_ratio - eps_tri, 20 max_offset - |offset| (paths;
# an always-met row at a single pose); then, each where its data are given, 18 force rows
# (cap - f of legs 1-9, compression; f + cap, tension), 18 joint rows (cos theta -
# cos max_angle) and 18 clearance rows (distance - least distance, mm): _Limits.groups
_HEX, _TRI, _OFF, _FORCE = 18, 19, 20, 21


def _row_name(row: int, limits: _Limits | None = None) -> tuple[str, int | None]:
    """The measure of a margin row and its leg (stroke, force: 1..9), joint (1..18) or pair
    (1..18); rows from 21 on follow ``limits``' groups (:meth:`_Limits.groups`)."""
    if row < 9:
        return "stroke_min", row + 1
    if row < 18:
        return "stroke_max", row - 8
    if row < _FORCE:
        return MEASURES[row - 16], None
    groups = limits.groups() if limits is not None else {"force": _FORCE}
    for measure, first in groups.items():
        if first <= row < first + 18:
            i = row - first
            return measure, (i % 9 + 1 if measure == "force" else i + 1)
    raise IndexError(f"no margin row {row}")


# --- the model on intervals ------------------------------------------------------------------


def model_enclosure(robot, pose: tuple, delta: tuple, ops=INTERVAL_OPS, load=None):
    """The nine legs, both ratios and (with a load) the static leg forces of the model on
    intervals (or duals).

    Parameters
    ----------
    robot : Robot-like
        Has ``geometry``, ``det_hex_home`` and ``det_tri_home``.
    pose : tuple of 6 Interval or Dual, each shape (M,)
        x, y, z (mm), alpha, beta, gamma (rad). Never pass one object for two quantities
        that may differ (``x * x`` of one object is evaluated as a square).
    delta : tuple of 3 Interval or Dual, shape (M,)
        Delta for z, alpha, beta (one object three times for a scalar Delta).
    ops : Ops
        :data:`~hybrid_opt.kinematics.INTERVAL_OPS` or :data:`~hybrid_opt.kinematics.DUAL_OPS`.
    load : Load, optional
        The load whose static leg forces to enclose; None: no forces.

    Returns
    -------
    legs : Interval or Dual, shape (9, M)
        mm.
    det_hex_ratio, det_tri_ratio : Interval or Dual, shape (M,)
        ``det / det(home)``.
    forces : Interval or Dual, shape (9, M), or None
        N, compression positive; None without a load.
    """
    kin, legs, rh, rt = kinematics_enclosure(robot, pose, delta, ops)
    if load is None:
        return legs, rh, rt, None
    return legs, rh, rt, force_enclosure(robot, kin, pose, load, ops)


def kinematics_enclosure(robot, pose: tuple, delta: tuple, ops=INTERVAL_OPS):
    """:func:`model_enclosure` without the forces, and the kinematics it came from.

    Returns
    -------
    kin : Kinematics
        The model's quantities on intervals or duals (for :func:`force_enclosure`).
    legs : Interval or Dual, shape (9, M)
        mm.
    det_hex_ratio, det_tri_ratio : Interval or Dual, shape (M,)
    """
    kin = inverse_kinematics(ops, robot.geometry, pose, delta)
    legs = concatenate([kin.hex_legs, kin.tri_legs])
    rh = kin.det_hex() / float(robot.det_hex_home)
    rt = kin.det_tri() / float(robot.det_tri_home)
    return kin, legs, rh, rt


def force_enclosure(robot, kin, pose: tuple, load, ops=INTERVAL_OPS):
    """The static leg forces (9, M), N, of :func:`kinematics_enclosure`'s ``kin`` at ``pose``
    (the same pose objects) under ``load``, on intervals or duals."""
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        parts = static_leg_forces(ops, robot.geometry, kin, pose, load)
    return concatenate(parts, new_axis=True)


def value_part(x):
    """The value interval of a dual (an enclosure over its box), anything else unchanged."""
    return x.val if isinstance(x, Dual) else x


def _spread(der: Interval, radius: np.ndarray) -> np.ndarray:
    """``sum_j max|der_j| r_j`` rounded up; der has a trailing axis p, radius shape (..., p)."""
    mag = der.mag()
    out = up(mag[..., 0] * radius[..., 0])
    for j in range(1, mag.shape[-1]):
        out = up(out + up(mag[..., j] * radius[..., j]))
    return out


def _centred(point: Interval, box: Dual, radius: np.ndarray) -> Interval:
    """``g(m) + g'(X) [-r, r]`` intersected with the plain enclosure ``g(X)``.

    A ``nan`` bound (0 * inf) is no information: the other bound is kept.
    """
    s = _spread(box.der, radius)
    lo = intersect_lower(down(point.lo - s), box.val.lo)
    hi = intersect_upper(up(point.hi + s), box.val.hi)
    return _raw(lo, hi)


def _raw(lo: np.ndarray, hi: np.ndarray) -> Interval:
    out = object.__new__(Interval)
    out.lo = lo
    out.hi = hi
    return out


def _force_margins(forces: Interval, limits: _Limits) -> tuple[np.ndarray, np.ndarray]:
    """The 18 force margins (rows 21-38 less 21) of forces (9, M): lower and upper bounds,
    N; a nan bound of the forces (no information) stays nan."""
    caps = limits.force_caps[:, None]
    return (
        np.concatenate([down(caps - forces.hi), down(forces.lo + caps)]),
        np.concatenate([up(caps - forces.lo), up(forces.hi + caps)]),
    )


def _margins(legs: Interval, rh: Interval, rt: Interval, limits: _Limits) -> Interval:
    """The 20 margins (rows, see ``_HEX``) of legs (9, M) and ratios (M,)."""
    below = legs - limits.lo[:, None]
    above = limits.hi[:, None] - legs
    mh = rh - limits.eps_hex
    mt = rt - limits.eps_tri
    return _raw(
        np.concatenate([below.lo, above.lo, mh.lo[None], mt.lo[None]]),
        np.concatenate([below.hi, above.hi, mh.hi[None], mt.hi[None]]),
    )


@dataclass(frozen=True)
class _Limits:
    lo: np.ndarray
    hi: np.ndarray
    eps_hex: float
    eps_tri: float
    max_offset: float
    #: (9,) N: the force caps ``(1 - margins.force) f_max``, or None (no force condition)
    force_caps: np.ndarray | None = None
    #: the load of the force condition (a :class:`~hybrid_opt.kinematics.Load`), or None
    load: object = None
    #: (18,) rad: the joints' tilt limits, or None (no joint condition)
    joint_limits: np.ndarray | None = None
    #: mm: the least axis distance of two legs (diameter + margins.clearance), or None
    clearance: float | None = None

    @staticmethod
    def make(
        lo_legs,
        hi_legs,
        eps_hex,
        eps_tri,
        max_offset=np.inf,
        force_caps=None,
        load=None,
        joint_limits=None,
        clearance=None,
    ) -> _Limits:
        lo = np.broadcast_to(np.asarray(lo_legs, dtype=float), (9,)).copy()
        hi = np.broadcast_to(np.asarray(hi_legs, dtype=float), (9,)).copy()
        vals = [float(eps_hex), float(eps_tri), float(max_offset)]
        if np.any(np.isnan(lo)) or np.any(np.isnan(hi)) or any(np.isnan(v) for v in vals):
            raise InputError("limits must not be nan")
        caps = None
        if force_caps is not None:
            caps = np.broadcast_to(np.asarray(force_caps, dtype=float), (9,)).copy()
            if not np.all(caps > 0) or load is None:  # nan refused too
                raise InputError("force caps must be > 0 N and come with a load")
        joints = None
        if joint_limits is not None:
            joints = np.broadcast_to(np.asarray(joint_limits, dtype=float), (18,)).copy()
            if not np.all((joints > 0) & (joints <= np.pi)):  # nan refused too
                raise InputError("joint limits must be in (0, pi] rad")
        if clearance is not None:
            clearance = float(clearance)
            if not clearance > 0:
                raise InputError("the clearance limit must be > 0 mm")
        return _Limits(
            lo,
            hi,
            vals[0],
            vals[1],
            vals[2],
            caps,
            load if caps is not None else None,
            joints,
            clearance,
        )

    def groups(self) -> dict[str, int]:
        """The optional row groups present and their first rows (18 rows each, in this
        order after the 21 fixed rows): ``force``, ``joint_angle``, ``clearance``."""
        out, row = {}, _FORCE
        for measure, on in (
            ("force", self.forces),
            ("joint_angle", self.joint_limits is not None),
            ("clearance", self.clearance is not None),
        ):
            if on:
                out[measure] = row
                row += 18
        return out

    @property
    def forces(self) -> bool:
        """Whether the force condition is part of the margins."""
        return self.force_caps is not None
