"""The split factors Delta that make one end pose singularity-free, proven by interval branch
and bound over Delta (1-D for a scalar Delta, the 3-D box for a per-freedom one).

:func:`delta_admissible_set` keeps boxes proven admissible (every Delta inside is
singularity-free), proven inadmissible (one margin < 0 on the whole box, named), and
undecided leftovers at the resolution limit; the pose is in mm and rad. The bounds over a
box come from :mod:`hybrid_opt.certify._delta_boxes`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from hybrid_opt.certify._condition import joint_label, pair_label
from hybrid_opt.certify._delta_boxes import (
    _PARTS,
    _budget,
    _delta_bounds,
    _evaluate_deltas,
    _pose_points,
    _resolution,
    _scope,
    _split,
    _split_dim,
)
from hybrid_opt.certify._margins import _HEX, _TRI, _Limits, _row_name
from hybrid_opt.kinematics import check_float_environment

__all__ = ["DeltaSet", "delta_admissible_set"]


@dataclass(frozen=True)
class DeltaSet:
    """The split factors that make one pose singularity-free, proven box by box.

    Boxes have shape (K, d, 2): ``[..., 0]`` the lower and ``[..., 1]`` the upper end, with
    d = 1 (a scalar Delta: the same value for z, alpha and beta) or 3 (z, alpha, beta).

    Attributes
    ----------
    per_freedom : bool
    bounds : np.ndarray, shape (d, 2)
        The Delta set searched (``delta_bounds``).
    admissible : np.ndarray, shape (K, d, 2)
        Proven: every Delta in these boxes is singularity-free. Adjacent 1-D intervals are
        merged.
    inadmissible : np.ndarray, shape (K, d, 2)
        Proven: no Delta in these boxes is singularity-free.
    excluded_by : tuple of (str, int or None)
        For each inadmissible box, the measure (and leg) proven broken on all of it.
    undecided : np.ndarray, shape (K, d, 2)
        Left at the resolution limit or the box budget: neither proven.
    boxes : int
        Boxes evaluated.
    time_s : float
    """

    per_freedom: bool
    bounds: np.ndarray
    admissible: np.ndarray
    inadmissible: np.ndarray
    excluded_by: tuple
    undecided: np.ndarray
    boxes: int
    time_s: float

    @property
    def proven_empty(self) -> bool:
        """True when every part of the set is proven inadmissible."""
        return len(self.admissible) == 0 and len(self.undecided) == 0

    @property
    def feasible(self) -> bool:
        """True when some Delta is proven admissible."""
        return len(self.admissible) > 0

    def measure(self, which: str = "admissible") -> float:
        """Total length (d = 1) or volume (d = 3) of ``admissible``, ``inadmissible`` or
        ``undecided``."""
        boxes = getattr(self, which)
        if len(boxes) == 0:
            return 0.0
        return float(np.sum(np.prod(boxes[..., 1] - boxes[..., 0], axis=1)))

    def exclusion_summary(self) -> dict:
        """Share of the searched set each measure excludes, e.g. ``{"leg 7 below its stroke
        limit": 0.62, ...}`` (fractions of the total length or volume)."""
        total = float(np.prod(self.bounds[:, 1] - self.bounds[:, 0]))
        out: dict[str, float] = {}
        if len(self.inadmissible) == 0:
            return out
        sizes = np.prod(self.inadmissible[..., 1] - self.inadmissible[..., 0], axis=1)
        for (measure, leg), size in zip(self.excluded_by, sizes, strict=True):
            key = _describe_measure(measure, leg)
            out[key] = out.get(key, 0.0) + float(size) / total if total > 0 else 1.0
        return dict(sorted(out.items(), key=lambda kv: -kv[1]))

    def reason(self) -> str:
        """Why no Delta works, with its scope, e.g. ``breaks the singularity-free condition
        for every scalar Delta in [0, 1] (proven): leg 7 below its stroke limit on 50.1 %,
        ...``; what is left undecided when not proven; empty when feasible."""
        if self.feasible:
            return ""
        scope = _scope(self.bounds, self.per_freedom)
        parts = ", ".join(f"{k} on {100 * v:.1f} %" for k, v in self.exclusion_summary().items())
        if self.proven_empty:
            return f"breaks the singularity-free condition for every {scope} (proven): {parts}"
        total = float(np.prod(self.bounds[:, 1] - self.bounds[:, 0]))
        share = self.measure("undecided") / total if total > 0 else 1.0
        return (
            f"no {scope} proven singularity-free; excluded: {parts or 'none'}; undecided: "
            f"{100 * share:.2g} % of the set (resolution or box budget reached)"
        )

    def nearest(self, delta) -> np.ndarray | None:
        """The proven-admissible Delta nearest to ``delta`` (shape (d,)), or None."""
        if not self.feasible:
            return None
        d = np.broadcast_to(np.asarray(delta, dtype=float), (self.bounds.shape[0],))
        clipped = np.clip(d[None, :], self.admissible[..., 0], self.admissible[..., 1])
        k = int(np.argmin(np.sum((clipped - d[None, :]) ** 2, axis=1)))
        return clipped[k]


def _describe_measure(measure: str, leg) -> str:
    if measure == "stroke_min":
        return f"leg {leg} below its stroke limit"
    if measure == "stroke_max":
        return f"leg {leg} above its stroke limit"
    if measure == "force":
        return f"leg {leg} force above its limit"
    if measure == "joint_angle":
        return f"{joint_label(leg)} above its angle limit"
    if measure == "clearance":
        return f"{pair_label(leg)} clearance below its margin"
    return f"{measure} below its margin"


def _merge_1d(boxes: np.ndarray) -> np.ndarray:
    if len(boxes) == 0:
        return boxes.reshape(0, 1, 2)
    iv = boxes[:, 0, :]
    iv = iv[np.argsort(iv[:, 0])]
    out = [iv[0].copy()]
    for lo, hi in iv[1:]:
        if lo <= out[-1][1]:
            out[-1][1] = max(out[-1][1], hi)
        else:
            out.append(np.array([lo, hi]))
    return np.array(out)[:, None, :]


def delta_admissible_set(
    robot,
    pose,
    *,
    lo_legs,
    hi_legs,
    eps_hex: float,
    eps_tri: float,
    delta_bounds=(0.0, 1.0),
    per_freedom: bool = False,
    resolution: float | None = None,
    max_boxes: int | None = None,
    stop_when_feasible: bool = False,
    force_caps=None,
    load=None,
    joint_limits=None,
    clearance=None,
) -> DeltaSet:
    """The split factors that make ``pose`` singularity-free, by interval branch and bound.

    Parameters
    ----------
    robot : Robot-like
    pose : array_like, shape (6,)
        The end pose (mm, rad), exact floats.
    lo_legs, hi_legs : array_like, shape (9,) or float
        Leg limits with the stroke margin applied, mm.
    eps_hex, eps_tri : float
        Ratio margins.
    delta_bounds : (lo, hi) or array_like, shape (d, 2)
        The Delta set to search.
    per_freedom : bool
        False: one scalar Delta for z, alpha and beta (1-D search); True: the 3-D box.
    resolution : float, optional
        A side of a box narrower than this is not cut; a box that cannot be cut is left
        undecided. Default ``1e-6`` (1-D) and ``1e-4`` (3-D) of the widest side of
        ``delta_bounds`` (in 3-D the box budget usually ends the search first).
    max_boxes : int, optional
        Budget of boxes to evaluate (default 20,000: about 3 s in 3-D, and far more than a
        1-D search needs); what is left when it runs out is undecided.
    stop_when_feasible : bool
        Stop at the first step that proves some box admissible (the rest is then left
        undecided): enough to know an end is feasible, and much cheaper in 3-D.
    force_caps : array_like, shape (9,), optional
        ``(1 - margins.force) f_max``, N: the static leg forces under ``load`` within
        ``[-cap, cap]`` join the condition; None: no force condition.
    load : Load, optional
        The load of the force condition.
    joint_limits : array_like, shape (18,), optional
        The joints' tilt limits, rad; None: no joint condition.
    clearance : float, optional
        The least axis distance of two legs, mm (diameter plus ``margins.clearance``);
        None: no clearance condition.

    Returns
    -------
    DeltaSet
        Every box proven admissible is singularity-free for each of its Deltas; every box
        proven inadmissible breaks one named margin for each of its Deltas; so a narrow
        admissible window can be missed only into ``undecided``, never proven away.
    """
    t0 = time.perf_counter()
    check_float_environment()
    limits = _Limits.make(
        lo_legs,
        hi_legs,
        eps_hex,
        eps_tri,
        force_caps=force_caps,
        load=load,
        joint_limits=joint_limits,
        clearance=clearance,
    )
    bounds = _delta_bounds(delta_bounds, per_freedom)
    d = bounds.shape[0]
    resolution = _resolution(bounds, resolution)
    max_boxes = _budget(bounds, max_boxes)
    pose_pts = _pose_points(pose)
    lo, hi = bounds[None, :, 0].copy(), bounds[None, :, 1].copy()
    adm, inadm, why, und = [], [], [], []
    evaluated = 0
    while len(lo):
        if evaluated + len(lo) > max_boxes:
            und.append(np.stack([lo, hi], axis=-1))
            break
        evaluated += len(lo)
        batch = _evaluate_deltas(robot, pose_pts, lo, hi, limits)
        mg = batch.margins
        good_rows = mg.lo >= 0.0
        good_rows[_HEX] &= batch.rh.lo > 0.0
        good_rows[_TRI] &= batch.rt.lo > 0.0
        ok = np.all(good_rows, axis=0)
        dead_rows = mg.hi < 0.0
        dead_rows[_HEX] |= batch.rh.hi <= 0.0
        dead_rows[_TRI] |= batch.rt.hi <= 0.0
        dead = dead_rows.any(axis=0) & ~ok
        boxes = np.stack([lo, hi], axis=-1)
        adm.append(boxes[ok])
        inadm.append(boxes[dead])
        for j in np.flatnonzero(dead):
            # the row that excludes the box by the widest margin
            rows = np.flatnonzero(dead_rows[:, j])
            why.append(_row_name(int(rows[np.argmin(mg.hi[rows, j])]), limits))
        rest = ~(ok | dead)
        dim = _split_dim(batch, ~good_rows, lo, hi, resolution)
        und.append(boxes[rest & (dim < 0)])
        go = rest & (dim >= 0)
        if stop_when_feasible and ok.any():
            und.append(boxes[go])
            break
        if not go.any():
            break
        lo, hi = _split(lo[go], hi[go], dim[go], _PARTS[d])
    admissible = np.concatenate(adm) if adm else np.zeros((0, d, 2))
    if d == 1:
        admissible = _merge_1d(admissible)
    undecided = np.concatenate(und) if und else np.zeros((0, d, 2))
    return DeltaSet(
        per_freedom=per_freedom,
        bounds=bounds,
        admissible=admissible,
        inadmissible=np.concatenate(inadm) if inadm else np.zeros((0, d, 2)),
        excluded_by=tuple(why),
        undecided=undecided,
        boxes=evaluated,
        time_s=time.perf_counter() - t0,
    )
