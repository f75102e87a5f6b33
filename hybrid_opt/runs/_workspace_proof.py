"""The proofs of a workspace map's chunk: each pose's verdict and its proven Delta intervals.

A pose admissible at some grid Delta is ``feasible``, its witness that grid value (free:
the sampled evaluation is the check's own test). For every other pose an interval branch and
bound over Delta (:func:`hybrid_opt.certify._pose_batch.delta_sets_batch`, all the chunk's
poses in one batch per level) proves it ``infeasible`` for every Delta in
``delta_bounds``, or finds a box of Deltas proven admissible (``feasible``, the witness the
box's midpoint), or runs out of its box budget (``undecided``). The condition is the map's,
load, joint and clearance rows included.

The intervals written are proven: every Delta of a listed scalar interval is admissible.
For a pose admissible on the grid, each run of consecutive admissible scalar grid values is
proven as one interval (cut a few times where needed; a part left unproven is not listed);
for a pose feasible only between grid values, the windows the search proved.
"""

from __future__ import annotations

import math

import numpy as np

from hybrid_opt.certify import delta_sets_batch
from hybrid_opt.runs._workspace_grid import Margins

__all__: list[str] = []

#: verdict codes (int8) and their words in workspace.csv
FEASIBLE, UNDECIDED, INFEASIBLE = 1, 0, -1
VERDICTS = {FEASIBLE: "feasible", UNDECIDED: "undecided", INFEASIBLE: "infeasible"}
#: a verdict's search per Delta mode (per_freedom False, True): slices per level (the last
#: repeated) and the budget of boxes per pose. A scalar search decides most poses on the
#: legs' enclosures of the first three levels' slices and the rest near a narrow window or
#: a crossing of two margins, where wide cuts mean few levels (a level costs mostly its
#: fixed number of array operations there); a 3-D box is cut side by side
VERDICT_SEARCH = {False: ((4, 4, 4, 16), 512), True: ((4, 4, 8), 4096)}
#: a scalar verdict box whose legs' enclosure straddles a stroke limit is cut on the legs
#: alone while wider than this fraction of the Delta bounds: the box holding one leg's
#: crossing of its limit is mostly proven inadmissible by another leg once narrow enough,
#: at a fraction of a full evaluation's cost
VERDICT_NARROW = 2.0**-16
#: a sampled run's proof: the grid steps of a start box at most (a longer run is cut at
#: grid values), slices per level and the budget of boxes per pose. Most runs of the
#: default 21 values are proven whole on the plain enclosures; a run they leave open is cut
#: on them alone (``INTERVAL_NARROW``)
RUN_CELLS, INTERVAL_PARTS, INTERVAL_BOXES = 20, (2,), 24
#: a run's box the plain enclosures leave open is cut on them alone while wider than this
#: fraction of the Delta bounds, then evaluated in full
INTERVAL_NARROW = 1.0 / 64


def proof_limits(robot, margins: Margins) -> dict:
    """The keyword arguments of the proofs' condition, the map's own: legs within their
    stroke less the margin (mm), the ratio margins, and where given the force caps (N) under
    the load, the joints' tilt limits (rad) and the least axis distance of two legs (mm)."""
    out = {
        "lo_legs": robot.leg_min + margins.stroke,
        "hi_legs": robot.leg_max - margins.stroke,
        "eps_hex": margins.det_hex_ratio,
        "eps_tri": margins.det_tri_ratio,
    }
    if margins.force_caps is not None:
        out.update(force_caps=margins.force_caps, load=margins.load)
    if margins.joint_limits is not None:
        out["joint_limits"] = margins.joint_limits
    least = margins.clearance_min
    if least is not None and least > 0:  # a least distance <= 0 holds for every pose
        out["clearance"] = least
    return out


def prove_chunk(
    robot,
    margins: Margins,
    limits: dict,
    poses: np.ndarray,
    feasible: np.ndarray,
    best_delta: np.ndarray,
    diag_ok: np.ndarray,
    values: np.ndarray,
    per_freedom: bool,
) -> dict:
    """Verdicts, witnesses and proven scalar intervals of a chunk's poses.

    Parameters
    ----------
    robot, margins
        The map's.
    limits : dict
        :func:`proof_limits`.
    poses : np.ndarray, shape (P, 6)
        mm, rad.
    feasible : np.ndarray of bool, shape (P,)
        Admissible at some grid Delta.
    best_delta : np.ndarray, shape (P, 3)
        The best grid Delta of each pose (the witness of a feasible one).
    diag_ok : np.ndarray of bool, shape (P, S)
        Admissible at each scalar grid value ``values`` (S,).
    values : np.ndarray, shape (S,)
    per_freedom : bool
        The map's Delta mode (the verdict's search is then over the 3-D box).

    Returns
    -------
    dict
        ``verdict`` (P,) int8 (:data:`VERDICTS`), ``witness`` (P, 3) (nan unless feasible),
        ``intervals`` (P,) list of str (``lo:hi;lo:hi``, rounded inward), ``boxes`` (P,)
        boxes evaluated.
    """
    n = poses.shape[0]
    verdict = np.where(feasible, FEASIBLE, UNDECIDED).astype(np.int8)
    witness = np.where(feasible[:, None], best_delta, np.nan)
    boxes = np.zeros(n, dtype=np.int64)
    found = [np.zeros((0, 2)), np.zeros(0, dtype=np.int64)]  # proven scalar boxes, poses
    open_ = np.flatnonzero(~feasible)
    if open_.size:
        sets = delta_sets_batch(
            robot,
            poses[open_],
            **limits,
            delta_bounds=margins.delta_bounds,
            per_freedom=per_freedom,
            parts=VERDICT_SEARCH[per_freedom][0],
            max_boxes=VERDICT_SEARCH[per_freedom][1],
            stop_when_feasible=True,
            narrow=VERDICT_NARROW,
        )
        boxes[open_] += sets.boxes
        verdict[open_[sets.feasible]] = FEASIBLE
        verdict[open_[sets.infeasible]] = INFEASIBLE
        w = _short(sets)
        witness[open_] = np.broadcast_to(w, (len(open_), 3)) if w.shape[1] == 1 else w
        if not per_freedom:
            found = [sets.admissible[:, 0, :], open_[sets.admissible_pose]]
    runs = _runs(diag_ok, values)
    if len(runs[2]):
        sets = delta_sets_batch(
            robot,
            poses,
            **limits,
            delta_bounds=margins.delta_bounds,
            start=runs,
            parts=INTERVAL_PARTS,
            # the budget is per pose: a long run on a fine grid is many pieces, each its own
            max_boxes=INTERVAL_BOXES * max(1, int(np.bincount(runs[2]).max())),
            pretest="plain",  # runs of admissible grid values: mostly admissible boxes
            narrow=INTERVAL_NARROW,
        )
        boxes += sets.boxes
        found = [
            np.concatenate([found[0], sets.admissible[:, 0, :]]),
            np.concatenate([found[1], sets.admissible_pose]),
        ]
    return {
        "verdict": verdict,
        "witness": witness,
        "intervals": _format(n, *found),
        "boxes": boxes,
    }


def _short(sets) -> np.ndarray:
    """Each pose's witness (P, d): the shortest decimal (in significant digits) of its widest
    admissible box's midpoint that still lies in that box; nan where none."""
    out = sets.witness()
    rows, box = sets.widest()
    for i, p in enumerate(rows.tolist()):
        for j in range(box.shape[1]):
            lo, hi = box[i, j]
            for digits in range(1, 18):
                v = float(f"{out[p, j]:.{digits}g}")
                if lo <= v <= hi:
                    out[p, j] = v
                    break
    return out


def _runs(diag_ok: np.ndarray, values: np.ndarray, cells: int | None = None):
    """The runs of consecutive admissible scalar grid values as start boxes, each cut at
    grid values into pieces of at most ``cells`` grid steps (default :data:`RUN_CELLS`): ``lo``
    (R, 1), ``hi`` (R, 1), pose (R,)."""
    cells = RUN_CELLS if cells is None else cells
    pad = np.zeros((diag_ok.shape[0], 1), dtype=bool)
    edge = np.diff(np.hstack([pad, diag_ok, pad]).astype(np.int8), axis=1)
    pose, k_start = np.nonzero(edge == 1)
    _, k_end = np.nonzero(edge == -1)  # row-major: the same order as the starts
    k_last = k_end - 1
    pieces = np.maximum(1, -(-(k_last - k_start) // cells))  # a one-value run: one piece
    first = np.repeat(k_start, pieces)
    step = np.arange(pieces.sum()) - np.repeat(np.cumsum(pieces) - pieces, pieces)
    a = first + step * cells
    b = np.minimum(a + cells, np.repeat(k_last, pieces))
    return values[a][:, None], values[b][:, None], np.repeat(pose, pieces)


def _format(n: int, boxes: np.ndarray, owner: np.ndarray) -> list[str]:
    """Each pose's proven intervals, merged where they touch, as ``lo:hi;...`` rounded inward
    (every printed interval lies inside a proven one)."""
    out = [""] * n
    if len(boxes) == 0:
        return out
    order = np.lexsort((boxes[:, 0], owner))
    lo, hi, owner = boxes[order, 0], boxes[order, 1], owner[order]
    # a box starts a merged interval unless it touches the widest reach of its pose's boxes
    # before it: that reach as an exact running maximum of the ranks of the upper ends,
    # offset per pose (the poses are sorted, so the maximum restarts with each pose)
    by_hi = np.argsort(hi, kind="stable")
    rank = np.empty(len(hi), dtype=np.int64)
    rank[by_hi] = np.arange(len(hi))
    reach = np.maximum.accumulate(rank + owner * len(hi)) - owner * len(hi)
    start = np.ones(len(lo), dtype=bool)
    start[1:] = (owner[1:] != owner[:-1]) | (lo[1:] > hi[by_hi[reach[:-1]]])
    first = np.flatnonzero(start)
    texts: dict[tuple[float, float], str] = {}  # most ends are grid values: few distinct
    for p, a, b in zip(
        owner[first].tolist(),
        lo[first].tolist(),
        np.maximum.reduceat(hi, first).tolist(),
        strict=True,
    ):
        key = (a, b)
        if key not in texts:
            texts[key] = _inward(a, b)
        out[p] = f"{out[p]};{texts[key]}" if out[p] else texts[key]
    return out


def _inward(lo: float, hi: float) -> str:
    """``lo:hi`` in 6 significant digits rounded inward (17 where that would empty it)."""
    a, b = _round(lo, up=True), _round(hi, up=False)
    if float(a) > float(b):
        return f"{lo!r}:{hi!r}"
    return f"{a}:{b}"


def _round(x: float, up: bool) -> str:
    s = f"{x:.6g}"
    v = float(s)
    if (v < x if up else v > x) and x != 0.0:
        step = 10.0 ** (math.floor(math.log10(abs(x))) - 5)
        s = f"{(v + step if up else v - step):.6g}"
        if (float(s) < x) if up else (float(s) > x):  # a decimal that rounds back
            s = repr(x)
    return s
