"""The singularity-free condition of :func:`~hybrid_opt.certify.check_poses` at the points
of a check, as the verification's measures (each with the model's rounding at its limit),
and the line that states its smallest margin.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from hybrid_opt.certify import joint_label, pair_label
from hybrid_opt.runs._verifier_log import _above, _below, _Measure
from hybrid_opt.runs._verifier_tolerances import LIMIT_RTOL, ROUND_MM, ROUND_RAD, ROUND_RATIO

if TYPE_CHECKING:
    from hybrid_opt.certify import PoseCheck

__all__: list[str] = []  # the verification's own helpers, nothing public


def _stroke_measures(legs, lo, hi) -> list[_Measure]:
    return [
        _above(
            "stroke_max",
            legs,
            hi,
            ROUND_MM,
            lambda k, v, lim: f"leg {k} at {v:.6f} mm, above its stroke limit {lim:.6f} mm",
        ),
        _below(
            "stroke_min",
            legs,
            lo,
            ROUND_MM,
            lambda k, v, lim: f"leg {k} at {v:.6f} mm, below its stroke limit {lim:.6f} mm",
        ),
    ]


def _condition_measures(chk: PoseCheck, stroke: bool = True) -> list[_Measure]:
    """The singularity-free condition of :func:`~hybrid_opt.certify.check_poses`' values,
    each with the model's rounding at its limit (``stroke=False``: without the legs, which
    a linear interpolation in leg space keeps within their strokes by convexity)."""
    out = _stroke_measures(chk.legs, chk.lo, chk.hi) if stroke else []
    for name, ratio, margin in (
        ("det_hex_ratio", chk.det_hex_ratio, chk.margin_hex),
        ("det_tri_ratio", chk.det_tri_ratio, chk.margin_tri),
    ):
        r = ratio[:, None]
        m = _below(
            name,
            r,
            margin,
            ROUND_RATIO,
            lambda k, v, lim, n=name: f"{n} {v:.6g} below its margin {lim:g}",
            legs=False,
        )
        m.bad = m.bad | ~(r > 0)  # home's positive sign
        out.append(m)
    d_lo, d_hi = chk.delta_bounds
    out.append(
        _above(
            "delta_max",
            chk.deltas.max(axis=1)[:, None],
            d_hi,
            0.0,
            lambda k, v, lim: f"Delta {v:.6g} above delta_bounds ({lim:.6g})",
            legs=False,
        )
    )
    out.append(
        _below(
            "delta_min",
            chk.deltas.min(axis=1)[:, None],
            d_lo,
            0.0,
            lambda k, v, lim: f"Delta {v:.6g} below delta_bounds ({lim:.6g})",
            legs=False,
        )
    )
    if chk.forces is not None:
        out.append(
            _above(
                "force",
                chk.force_magnitudes(),
                chk.force_limits,
                LIMIT_RTOL * chk.force_limits,
                lambda k, v, lim: f"leg {k} static force |f| {v:.4f} N above its cap {lim:.4f} N",
            )
        )
    if chk.joint_angles is not None:
        out.append(
            _above(
                "joint_angle",
                chk.joint_angles,
                chk.joint_limits,
                ROUND_RAD,
                lambda k, v, lim: (
                    f"{joint_label(k)} at {np.rad2deg(v):.4f} deg, "
                    f"above its limit {np.rad2deg(lim):.4g} deg"
                ),
            )
        )
    if chk.clearances is not None:
        gap = np.where(np.isnan(chk.clearances), -np.inf, chk.clearances)
        out.append(
            _below(
                "clearance",
                gap,
                chk.clearance_margin,
                ROUND_MM,
                lambda k, v, lim: f"{pair_label(k)} clearance {v:.4f} mm below {lim:g} mm",
            )
        )
    return out


def _worst_condition(chk: PoseCheck) -> str:
    w = chk.worst()
    leg = f" (leg {w['leg']})" if w["leg"] and w["measure"] in ("stroke", "force") else ""
    return f"smallest normalised margin {w['normalised_margin']:.4g}: {w['measure']}{leg}"


def _record_strokes(log, problem, legs: np.ndarray, where) -> None:
    """Record the legs (N, 9), mm, of ``where``'s rows within their strokes less the stroke
    margin (the path and the profile check alike)."""
    m = problem.margins
    lo, hi = problem.robot.leg_min + m.stroke, problem.robot.leg_max - m.stroke
    log.record(
        "legs within their strokes (l columns)",
        where,
        _stroke_measures(legs, lo, hi),
        f"smallest distance to a limit {np.min(np.minimum(legs - lo, hi - legs)):.4f} mm",
    )
