"""Certification: a planned path re-checked densely against the true model."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from hybrid_opt.feasibility import PoseCheck, Violation, check_poses, violation_runs
from hybrid_opt.path import PlannedPath, nominal_poses

if TYPE_CHECKING:
    from hybrid_opt.problem import Problem

__all__ = ["DENSE_FACTOR", "Certificate", "certify", "dense_u"]

#: the dense re-check uses at least this many times the planning samples
DENSE_FACTOR = 10


@dataclass(frozen=True)
class Certificate:
    """The outcome of a dense re-check of a path.

    Attributes
    ----------
    certified : bool
        True only if every dense point is singularity-free with the margins and both ratios
        keep home's (positive) sign.
    n_checked : int
        Dense points checked.
    violations : list of Violation
    worst : dict
        The smallest normalised margin: ``u``, ``measure``, ``leg``, ``normalised_margin``.
    min_stroke_margin : float
        Smallest distance of a leg to its physical stroke limits over the dense grid, mm.
    min_det_hex_ratio, min_det_tri_ratio : float
    max_offset : float
        Largest distance of the position from the nominal path over the dense grid, mm.
    """

    certified: bool
    n_checked: int
    violations: list[Violation]
    worst: dict
    min_stroke_margin: float
    min_det_hex_ratio: float
    min_det_tri_ratio: float
    max_offset: float

    def reason(self, limit: int = 3) -> str:
        if self.certified:
            return ""
        parts = [v.describe() for v in self.violations[:limit]]
        more = len(self.violations) - limit
        if more > 0:
            parts.append(f"and {more} more")
        return "; ".join(parts)


def dense_u(samples: int, factor: int = DENSE_FACTOR) -> np.ndarray:
    """A grid of ``(samples - 1) * factor + 1`` values of u that contains the samples."""
    return np.linspace(0.0, 1.0, (samples - 1) * factor + 1)


def certify(
    problem: Problem, path: PlannedPath, factor: int = DENSE_FACTOR
) -> tuple[Certificate, PoseCheck]:
    """Re-check a path against the true model at ``factor`` times its samples: the
    singularity-free condition, and the position offset from the nominal path within
    ``detour.max_offset``.

    Returns the certificate and the dense :class:`PoseCheck` (for plots and metrics).
    """
    u = dense_u(len(path.u), factor)
    poses, deltas = path.curve(u)
    chk = check_poses(problem, poses, deltas)
    offset = np.linalg.norm(
        poses[:, :3] - nominal_poses(problem.start, problem.goal, u)[:, :3], axis=1
    )
    # 1e-9 mm: the offset of a path at max_offset is computed, not exact
    off_viol = violation_runs("offset", None, offset, problem.detour.max_offset + 1e-9, True, u)
    violations = sorted(chk.violations(u) + off_viol, key=lambda v: (v.u_from, v.measure))
    cert = Certificate(
        certified=chk.all_ok and not off_viol,
        n_checked=len(u),
        violations=violations,
        worst=chk.worst(u),
        min_stroke_margin=float(np.min(chk.stroke_margin)),
        min_det_hex_ratio=float(np.min(chk.det_hex_ratio)),
        min_det_tri_ratio=float(np.min(chk.det_tri_ratio)),
        max_offset=float(np.max(offset)),
    )
    return cert, chk
