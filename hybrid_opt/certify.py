"""Paths, their dense certification against the true model, and the results planners return."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from hybrid_opt.feasibility import PoseCheck, Violation, check_poses, violation_runs
from hybrid_opt.path import nominal_poses

#: the dense re-check uses at least this many times the planning samples
DENSE_FACTOR = 10


@dataclass(frozen=True)
class PlannedPath:
    """A path as a planner defines it: samples and the continuous curve between them.

    Attributes
    ----------
    method : str
    u : np.ndarray, shape (N,)
        Planning samples in [0, 1].
    poses : np.ndarray, shape (N, 6)
        End-effector poses at the samples, mm and rad.
    deltas : np.ndarray, shape (N, 3)
        Split factor (z, alpha, beta) at the samples.
    curve : callable
        ``curve(u) -> (poses (M, 6), deltas (M, 3))`` for any u in [0, 1]: the planner's own
        interpolation, which certification samples densely.
    derivatives : callable or None
        ``derivatives(u) -> (q, dq/du, d2q/du2)``, each (M, 9) with ``q = [pose, delta]``
        (mm, rad, 1), for paths that are twice differentiable in u; None for a path that is
        not (the greedy one, linear between samples).
    """

    method: str
    u: np.ndarray
    poses: np.ndarray
    deltas: np.ndarray
    curve: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]] = field(repr=False)
    derivatives: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]] | None = field(
        default=None, repr=False
    )


def offset_path(problem, method: str, u, offset, delta, differentiable: bool = True) -> PlannedPath:
    """A path that departs from the nominal septic path by a position offset, orientation
    nominal, with a split factor along it.

    Parameters
    ----------
    problem : Problem
    method : str
    u : np.ndarray, shape (N,)
        Planning samples.
    offset, delta : callable
        ``offset(u, k)`` -> (M, 3) mm and ``delta(u, k)`` -> (M, 3): the k-th u-derivative
        (k = 0, and 1, 2 when ``differentiable``).
    """
    u = np.asarray(u, dtype=float)

    def curve(uu):
        uu = np.asarray(uu, dtype=float)
        poses = nominal_poses(problem.start, problem.goal, uu)
        poses[:, :3] += offset(uu, 0)
        return poses, delta(uu, 0)

    def derivatives(uu):
        uu = np.asarray(uu, dtype=float)
        poses, deltas = curve(uu)
        out = [np.hstack([poses, deltas])]
        for k in (1, 2):
            dp = nominal_poses(problem.start, problem.goal, uu, k)
            dp[:, :3] += offset(uu, k)
            out.append(np.hstack([dp, delta(uu, k)]))
        return tuple(out)

    poses, deltas = curve(u)
    return PlannedPath(method, u, poses, deltas, curve, derivatives if differentiable else None)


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
    problem, path: PlannedPath, factor: int = DENSE_FACTOR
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


@dataclass(frozen=True)
class PlanResult:
    """What a planner returns: always a status and a reason, never a bare ``None``.

    Attributes
    ----------
    method : str
    status : str
        ``"certified"``, ``"not_certified"`` (a path that failed the dense re-check),
        ``"infeasible"`` (proven: no singularity-free path exists) or ``"failed"`` (the
        planner found no path; the reason says where and why).
    reason : str
        Empty when certified.
    path : PlannedPath
        The planner's path (for failures, the best it had; it is not certified).
    certificate : Certificate
    solve_time_s : float
    info : dict
        Planner-specific facts (e.g. IPOPT's status and iterations).
    """

    method: str
    status: str
    reason: str
    path: PlannedPath
    certificate: Certificate
    solve_time_s: float
    info: dict = field(default_factory=dict)

    @property
    def certified(self) -> bool:
        return self.status == "certified" and self.certificate.certified

    def metrics(self, problem) -> dict:
        """Summary metrics (MODEL.md ``summary.json``); mm, rad, s."""
        p = self.path
        legs = problem.robot.leg_lengths(p.poses, p.deltas)
        c = self.certificate
        return {
            "status": self.status,
            "certified": self.certified,
            "reason": self.reason,
            "min_stroke_margin": c.min_stroke_margin,
            "min_det_hex_ratio": c.min_det_hex_ratio,
            "min_det_tri_ratio": c.min_det_tri_ratio,
            "max_offset": c.max_offset,  # over the dense grid, like the minima
            "max_delta_step": float(np.max(np.abs(np.diff(p.deltas, axis=0)))),
            "max_leg_step": [float(x) for x in np.max(np.abs(np.diff(legs, axis=0)), axis=0)],
            "solve_time_s": self.solve_time_s,
            "duration_s": None,  # filled in by hybrid_opt.timing for a timed path
            "duration_naive_s": None,
            "duration_lower_bound_s": None,
            "samples": len(p.u),
            "dense_points_checked": c.n_checked,
            "worst": c.worst,
            "violations": [v.to_dict() for v in c.violations[:20]],
            **self.info,
        }
