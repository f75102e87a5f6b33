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

from typing import TYPE_CHECKING

import numpy as np

from hybrid_opt.certify import prepare_box_kernels
from hybrid_opt.kinematics import kernel_digest, kernel_for, kernel_function

if TYPE_CHECKING:
    import casadi as ca

    from hybrid_opt._runtime.batch_kernel import BatchKernel
    from hybrid_opt.runs._workspace_grid import Margins

__all__ = ["condition_function", "condition_kernel", "prepare_kernels"]


def _constants(robot, margins: Margins) -> tuple[np.ndarray, np.ndarray, float, float]:
    """The legs' limits less the stroke margin (9,) mm, and both ratio margins."""
    lo = robot.leg_min + margins.stroke
    hi = robot.leg_max - margins.stroke
    return lo, hi, float(margins.det_hex_ratio), float(margins.det_tri_ratio)


def condition_function(robot, margins: Margins) -> ca.Function:
    """``condition(pose[6], delta[3]) -> (ok, margin)``: ``ok`` 1.0 where every leg is
    within its limits and both ratios reach their margins and are positive (else 0.0), and
    the smallest normalised margin (the strokes' as a fraction of half the usable stroke)."""
    import casadi as ca

    from hybrid_opt.kinematics import literal

    lo, hi, eps_hex, eps_tri = _constants(robot, margins)
    half = 0.5 * (hi - lo)  # numpy's divisor, one rounding per leg as there
    pose, delta = ca.SX.sym("pose", 6), ca.SX.sym("delta", 3)
    kinematics = kernel_function(robot)  # built as the kinematics kernel's (simplified)
    with literal():  # its instructions taken over as they are, then the arithmetic's
        legs, rh, rt = kinematics(pose, delta)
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
    return ca.Function("condition", [pose, delta], [ok, margin])


def condition_kernel(robot, margins: Margins) -> BatchKernel | None:
    """:func:`condition_function` compiled, when at hand (else compiled in the background and
    None meanwhile, looked up again every few seconds: the kinematics kernel and numpy
    evaluate; not the quick compiler's library, slower than those: 0.17 against 0.105 s for
    200,000 points)."""
    from hybrid_opt._runtime import kernel_cache

    lo, hi, eps_hex, eps_tri = _constants(robot, margins)
    place = (
        str(kernel_cache.cache_dir()),
        kernel_digest(robot),
        lo.tobytes(),
        hi.tobytes(),
        eps_hex,
        eps_tri,
    )
    return kernel_cache.batched_later(place, lambda: condition_function(robot, margins))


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
