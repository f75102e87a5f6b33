"""The sign argument: a determinant ratio (``det_hex_ratio`` or ``det_tri_ratio``) proven < 0
for every Delta of a set at one pose (mm, rad), box by box, or a Delta where it is proven > 0.

A ratio of the sign opposite to home's for every Delta shows that no split of the pose
between hexapod and tripod avoids the singularity. The bounds over a box come from
:mod:`hybrid_opt.certify._delta_boxes`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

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
from hybrid_opt.certify._margins import _HEX, _TRI, _Limits
from hybrid_opt.errors import InputError
from hybrid_opt.kinematics import check_float_environment

__all__ = ["SignProof", "prove_ratio_negative"]


@dataclass(frozen=True)
class SignProof:
    """The sign argument at one pose: a ratio negative for every Delta of a set.

    Attributes
    ----------
    measure : str
        ``"det_hex_ratio"`` or ``"det_tri_ratio"``.
    negative : bool
        Proven: the ratio is < 0 for every Delta of ``bounds``.
    positive_at : np.ndarray or None, shape (d,)
        A Delta where the ratio is proven > 0 (then ``negative`` is False).
    max_upper_bound : float
        The largest proven upper bound of the ratio over the boxes (< 0 when negative).
    bounds : np.ndarray, shape (d, 2)
    per_freedom : bool
    boxes : int
    time_s : float
    """

    measure: str
    negative: bool
    positive_at: np.ndarray | None
    max_upper_bound: float
    bounds: np.ndarray
    per_freedom: bool
    boxes: int
    time_s: float
    undecided: np.ndarray = field(default_factory=lambda: np.zeros((0, 1, 2)))

    @property
    def sign(self) -> int:
        """-1 proven negative everywhere, +1 proven positive somewhere, 0 undecided."""
        if self.negative:
            return -1
        return 1 if self.positive_at is not None else 0

    def reason(self) -> str:
        """``det_hex_ratio < 0 for every scalar Delta in [0, 1] (proven; max ...)``."""
        scope = _scope(self.bounds, self.per_freedom)
        if self.negative:
            return (
                f"{self.measure} < 0 for every {scope} (proven; at most {self.max_upper_bound:.4g})"
            )
        if self.positive_at is not None:
            return f"{self.measure} > 0 at Delta = {np.round(self.positive_at, 6).tolist()}"
        return f"the sign of {self.measure} over every {scope} is undecided"


def prove_ratio_negative(
    robot,
    pose,
    measure: str = "det_hex_ratio",
    *,
    delta_bounds=(0.0, 1.0),
    per_freedom: bool = False,
    resolution: float | None = None,
    max_boxes: int | None = None,
) -> SignProof:
    """Prove ``measure < 0`` for every Delta of ``delta_bounds`` at ``pose``, or find a Delta
    where it is proven > 0.

    Parameters
    ----------
    robot : Robot-like
    pose : array_like, shape (6,)
    measure : str
        ``"det_hex_ratio"`` or ``"det_tri_ratio"``.
    delta_bounds, per_freedom, resolution, max_boxes
        As for :func:`delta_admissible_set`.

    Returns
    -------
    SignProof
    """
    if measure not in ("det_hex_ratio", "det_tri_ratio"):
        raise InputError("measure must be det_hex_ratio or det_tri_ratio")
    t0 = time.perf_counter()
    check_float_environment()
    bounds = _delta_bounds(delta_bounds, per_freedom)
    d = bounds.shape[0]
    resolution = _resolution(bounds, resolution)
    max_boxes = _budget(bounds, max_boxes)
    limits = _Limits.make(-1e300, 1e300, 0.0, 0.0)  # only the ratio rows matter here
    row = _HEX if measure == "det_hex_ratio" else _TRI
    pose_pts = _pose_points(pose)
    lo, hi = bounds[None, :, 0].copy(), bounds[None, :, 1].copy()
    evaluated = 0
    worst = -np.inf
    und = []
    positive_at = None
    while len(lo):
        if evaluated + len(lo) > max_boxes:
            und.append(np.stack([lo, hi], axis=-1))
            break
        evaluated += len(lo)
        batch = _evaluate_deltas(robot, pose_pts, lo, hi, limits)
        r, r_mid = (batch.rh, batch.rh_mid) if row == _HEX else (batch.rt, batch.rt_mid)
        neg = r.hi < 0.0
        if np.any(neg):
            worst = max(worst, float(np.max(r.hi[neg])))
        pos = np.flatnonzero(r_mid.lo > 0.0)
        if len(pos):
            positive_at = batch.mid[pos[0]].copy()
            break
        rest = ~neg
        rows = np.zeros((batch.smear.shape[0], len(lo)), dtype=bool)
        rows[row] = True
        dim = _split_dim(batch, rows, lo, hi, resolution)
        und.append(np.stack([lo, hi], axis=-1)[rest & (dim < 0)])
        go = rest & (dim >= 0)
        if not go.any():
            break
        lo, hi = _split(lo[go], hi[go], dim[go], _PARTS[d])
    undecided = np.concatenate(und) if und else np.zeros((0, d, 2))
    negative = positive_at is None and len(undecided) == 0
    return SignProof(
        measure=measure,
        negative=negative,
        positive_at=positive_at,
        max_upper_bound=worst if negative else float("nan"),
        bounds=bounds,
        per_freedom=per_freedom,
        boxes=evaluated,
        time_s=time.perf_counter() - t0,
        undecided=undecided,
    )
