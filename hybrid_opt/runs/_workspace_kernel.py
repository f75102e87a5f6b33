"""The workspace map's condition of legs and ratios, compiled whole: each (pose, Delta) in, its
admissibility and normalised margin out.

The kinematics kernel (:func:`~hybrid_opt.kinematics.legs_and_ratios`) hands numpy nine legs
and two ratios per evaluation, and numpy then took more time than the kernel to turn them
into the margin (seven passes over (N, 9) arrays). This kernel is the kinematics kernel's
own expressions with that arithmetic appended (the strokes less the margin and the ratio
margins as constants), the same operations as
:func:`hybrid_opt.runs._workspace_eval._evaluate_flat`'s numpy in the same order, so its
results are those of the kinematics kernel followed by numpy, bit for bit (tested). It is
compiled in the background like every kernel; until it is in the cache the map takes the
kinematics kernel and numpy (not the quick compiler's library: slower than those).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from hybrid_opt.certify import prepare_box_kernels
from hybrid_opt.kinematics import kernel_digest, kernel_for, kernel_function, trig_function

if TYPE_CHECKING:
    import casadi as ca

    from hybrid_opt._runtime.batch_kernel import BatchKernel
    from hybrid_opt.runs._workspace_grid import Margins

__all__ = ["Condition", "condition_function", "condition_kernel", "prepare_kernels"]


def _constants(robot, margins: Margins) -> tuple[np.ndarray, np.ndarray, float, float]:
    """The legs' limits less the stroke margin (9,) mm, and both ratio margins."""
    lo = robot.leg_min + margins.stroke
    hi = robot.leg_max - margins.stroke
    return lo, hi, float(margins.det_hex_ratio), float(margins.det_tri_ratio)


def condition_function(robot, margins: Margins) -> ca.Function:
    """``condition(pose[6], delta[3], trig[6]) -> (ok, margin)`` (``trig``: the cosines and
    sines of the pose's angles, :func:`~hybrid_opt.kinematics.trig_function`'s, computed once
    per pose for its K Deltas): ``ok`` 1.0 where every leg is
    within its limits and both ratios reach their margins and are positive (else 0.0), and
    the smallest normalised margin (the strokes' as a fraction of half the usable stroke)."""
    import casadi as ca

    from hybrid_opt.kinematics import literal

    lo, hi, eps_hex, eps_tri = _constants(robot, margins)
    half = 0.5 * (hi - lo)  # numpy's divisor, one rounding per leg as there
    pose, delta, trig = ca.SX.sym("pose", 6), ca.SX.sym("delta", 3), ca.SX.sym("trig", 6)
    kinematics = kernel_function(robot, given_trig=True)  # built as the kinematics kernel's
    with literal():  # its instructions taken over as they are, then the arithmetic's
        legs, rh, rt = kinematics(pose, delta, trig)
        stroke_n = None
        inside = None
        for k in range(9):
            to_limit = ca.fmin(legs[k] - float(lo[k]), float(hi[k]) - legs[k])
            scaled = to_limit / float(half[k])
            stroke_n = scaled if stroke_n is None else ca.fmin(stroke_n, scaled)
            holds = to_limit >= 0.0
            inside = holds if inside is None else ca.logic_and(inside, holds)
        margin = ca.fmin(stroke_n, ca.fmin(rh - eps_hex, rt - eps_tri))
        ok = ca.logic_and(
            ca.logic_and(ca.logic_and(inside, rh >= eps_hex), rt >= eps_tri),
            ca.logic_and(rh > 0.0, rt > 0.0),
        )
    return ca.Function("condition", [pose, delta, trig], [ok, margin])


@dataclass(frozen=True)
class Condition:
    """The compiled condition: the pose trig kernel and the condition kernel."""

    trig: BatchKernel
    condition: BatchKernel

    def __call__(self, flat_poses: np.ndarray, flat_deltas: np.ndarray, k: int):
        """``ok`` (bool) and ``margin`` (N,) of flat (pose, Delta) pairs, pose major with
        ``k`` per pose (each pose's trig computed once)."""
        (trig,) = self.trig(flat_poses[::k])
        ok, margin = self.condition(flat_poses, flat_deltas, np.repeat(trig, k, axis=0))
        return ok[:, 0] != 0.0, margin[:, 0]


def condition_kernel(robot, margins: Margins) -> Condition | None:
    """:func:`condition_function` compiled, when at hand (else compiled in the background and
    None meanwhile, looked up again every few seconds: the kinematics kernel and numpy
    evaluate; not the quick compiler's library, slower than those: 0.17 against 0.105 s for
    200,000 points)."""
    from hybrid_opt._runtime import kernel_cache

    lo, hi, eps_hex, eps_tri = _constants(robot, margins)
    folder = str(kernel_cache.cache_dir())
    place = (folder, kernel_digest(robot), lo.tobytes(), hi.tobytes(), eps_hex, eps_tri)
    condition = kernel_cache.batched_later(place, lambda: condition_function(robot, margins))
    trig = kernel_cache.batched_later((folder, "pose_trig"), trig_function)
    return None if condition is None or trig is None else Condition(trig, condition)


def prepare_kernels(robot, margins: Margins, per_freedom: bool) -> None:
    """A large map's kernels looked up in the parent before its workers start, so that they
    are compiled once: the kinematics kernel (compiled here when the cache lacks it) and
    :func:`condition_kernel` (in the background by default); the proofs' kernels only in
    ``now`` mode, where each worker would compile them at once (in the background their
    compile is scheduled once anyway, and the program costs the parent 0.3 s to build)."""
    from hybrid_opt._runtime import kernel_cache

    kernel_for(robot)
    condition_kernel(robot, margins)
    if kernel_cache.compile_mode() == "now":
        prepare_box_kernels(robot, per_freedom)
