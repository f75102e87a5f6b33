"""Checks of the start and the goal before any planning, and the sign argument.

A singularity-free path needs ``det_hex_ratio >= eps > 0`` and ``det_tri_ratio >= eps > 0``
at both of its ends. If at an end one of the ratios is negative for every admissible Delta,
the determinant must pass through zero on the way (MODEL.md): no singularity-free path
exists, whatever the planner. More generally, an end that is singularity-free for no
admissible Delta makes the problem infeasible.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from hybrid_opt.feasibility import PoseCheck, check_poses

if TYPE_CHECKING:
    from hybrid_opt.problem import Problem

#: Delta values scanned per freedom when looking for an admissible Delta at an end
DELTA_GRID = 201
DELTA_GRID_PER_FREEDOM = 21


def delta_candidates(problem: Problem, per_freedom: bool = False) -> np.ndarray:
    """Admissible split factors to scan, shape (M, 3), the problem's Delta first."""
    lo, hi = problem.delta_bounds
    if per_freedom:
        g = np.linspace(lo, hi, DELTA_GRID_PER_FREEDOM)
        grid = np.array(list(itertools.product(g, g, g)))
    else:
        g = np.linspace(lo, hi, DELTA_GRID)
        grid = np.repeat(g[:, None], 3, axis=1)
    return np.vstack([problem.delta[None, :], grid])


@dataclass(frozen=True)
class EndpointReport:
    """How one end of the path stands.

    Attributes
    ----------
    name : str
        ``"start"`` or ``"goal"``.
    pose : np.ndarray, shape (6,)
    at_delta : PoseCheck
        The condition at the problem's Delta.
    feasible_deltas : np.ndarray, shape (K, 3)
        Scanned admissible Deltas that make the end singularity-free (may be empty).
    hex_sign, tri_sign : int
        +1 if the ratio is positive for some scanned Delta, -1 if negative for all of them.
    reasons : list of str
        Why no scanned Delta works (the leg or measure each candidate breaks most often).
    """

    name: str
    pose: np.ndarray
    at_delta: PoseCheck
    feasible_deltas: np.ndarray
    hex_sign: int
    tri_sign: int
    reasons: list[str]

    @property
    def ok_at_delta(self) -> bool:
        return self.at_delta.all_ok

    @property
    def feasible(self) -> bool:
        return len(self.feasible_deltas) > 0


def check_endpoint(
    problem, name: str, pose: np.ndarray, per_freedom: bool = False
) -> EndpointReport:
    """Check one end at the problem's Delta and over a grid of admissible Deltas."""
    cand = delta_candidates(problem, per_freedom)
    poses = np.repeat(np.asarray(pose, dtype=float)[None, :], len(cand), axis=0)
    chk = check_poses(problem, poses, cand)
    at_delta = chk.take(slice(0, 1))  # the candidates start with the problem's Delta
    hex_sign = 1 if np.any(chk.det_hex_ratio > 0) else -1
    tri_sign = 1 if np.any(chk.det_tri_ratio > 0) else -1
    reasons: list[str] = []
    if not chk.ok.any():
        counts: dict[str, int] = {}
        for k in range(9):
            c = int(np.sum(chk.legs[:, k] > chk.hi[k]))
            if c:
                counts[f"leg {k + 1} above its stroke limit"] = c
            c = int(np.sum(chk.legs[:, k] < chk.lo[k]))
            if c:
                counts[f"leg {k + 1} below its stroke limit"] = c
        for m, vals, eps in (
            ("det_hex_ratio", chk.det_hex_ratio, problem.margins.det_hex_ratio),
            ("det_tri_ratio", chk.det_tri_ratio, problem.margins.det_tri_ratio),
        ):
            c = int(np.sum(vals < eps))
            if c:
                counts[f"{m} below its margin {eps:g} (best {np.max(vals):.4f})"] = c
        total = len(cand)
        reasons = [
            f"{what} for {c}/{total} Deltas"
            for what, c in sorted(counts.items(), key=lambda kv: -kv[1])
        ]
    return EndpointReport(
        name=name,
        pose=np.asarray(pose, dtype=float),
        at_delta=at_delta,
        feasible_deltas=cand[chk.ok],
        hex_sign=hex_sign,
        tri_sign=tri_sign,
        reasons=reasons,
    )


@dataclass(frozen=True)
class Feasibility:
    """Both ends checked, and whether the problem is proven infeasible (and why)."""

    start: EndpointReport
    goal: EndpointReport
    proven_infeasible: bool
    reason: str


def check_endpoints(problem: Problem, per_freedom: bool = False) -> Feasibility:
    """Check start and goal; decide whether no singularity-free path can exist.

    The scan covers ``DELTA_GRID`` scalar Deltas (or ``DELTA_GRID_PER_FREEDOM``^3 per-freedom
    ones) in ``delta_bounds``, plus the problem's own Delta.
    """
    s = check_endpoint(problem, "start", problem.start, per_freedom)
    g = check_endpoint(problem, "goal", problem.goal, per_freedom)
    reasons = []
    for measure in ("hex", "tri"):
        ss, gs = getattr(s, f"{measure}_sign"), getattr(g, f"{measure}_sign")
        if ss != gs:
            neg = "start" if ss < 0 else "goal"
            pos = "goal" if ss < 0 else "start"
            reasons.append(
                f"det_{measure}_ratio changes sign between start and goal (negative at the {neg} "
                f"for every admissible Delta, positive at the {pos}): every path crosses "
                f"det = 0, a singularity"
            )
        elif ss < 0:
            reasons.append(
                f"det_{measure}_ratio is negative at both ends for every admissible Delta: "
                "both lie beyond a singularity from home's assembly mode"
            )
    for end in (s, g):
        if not end.feasible:
            reasons.append(
                f"the {end.name} is singularity-free for no admissible Delta: "
                + ", ".join(end.reasons[:6])
            )
    return Feasibility(start=s, goal=g, proven_infeasible=bool(reasons), reason="; ".join(reasons))
