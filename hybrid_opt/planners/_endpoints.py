"""Checks of the start and the goal before any planning, and the sign argument, as proofs.

A singularity-free path needs both ends singularity-free. At each end the set of split
factors that make it so is found by interval branch and bound over the whole Delta set
(:func:`hybrid_opt.certify.delta_admissible_set`: the interval ``delta_bounds`` for a scalar
Delta, the box ``delta_bounds^3`` for a per-freedom one). A problem is *proven infeasible*
only by a proof, and its reason states the proof's scope:

- an end at which the set is proven empty (every Delta of the scope breaks a named margin);
- the sign argument (docs/model.md): a ratio proven negative at an end for every Delta of the
  scope; if it is proven positive at the other end, every path between them crosses
  ``det = 0``.

A narrow admissible window is found (its boxes are proven admissible), never proven away;
what the search cannot decide at its resolution is left undecided, which proves nothing.
"""

from __future__ import annotations

import dataclasses
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from hybrid_opt.certify import (
    DeltaSet,
    PoseCheck,
    SignProof,
    check_poses,
    delta_admissible_set,
    prove_ratio_negative,
)
from hybrid_opt.problem import require_problem

if TYPE_CHECKING:
    from hybrid_opt.problem import Problem

__all__ = [
    "EndpointReport",
    "Feasibility",
    "check_endpoint",
    "check_endpoints",
    "scalar_verdict",
    "scope_of",
]


def scope_of(problem: Problem, per_freedom: bool) -> str:
    """``scalar Delta in [0, 1]`` or ``(Delta_z, Delta_alpha, Delta_beta) in [0, 1]^3``."""
    lo, hi = problem.delta_bounds
    if per_freedom:
        return f"(Delta_z, Delta_alpha, Delta_beta) in [{lo:g}, {hi:g}]^3"
    return f"scalar Delta in [{lo:g}, {hi:g}]"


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
    admissible : DeltaSet
        The split factors proven to make the end singularity-free (boxes), those proven not
        to, and the undecided rest.
    signs : dict of str to SignProof
        The sign argument for ``det_hex_ratio`` and ``det_tri_ratio``, made when no Delta is
        proven admissible (empty otherwise: a proven-admissible Delta has both ratios > 0).
    """

    name: str
    pose: np.ndarray
    at_delta: PoseCheck
    admissible: DeltaSet
    signs: dict[str, SignProof] = field(default_factory=dict)

    @property
    def ok_at_delta(self) -> bool:
        return self.at_delta.all_ok

    @property
    def feasible(self) -> bool:
        """Some Delta is proven to make this end singularity-free."""
        return self.admissible.feasible

    def sign(self, measure: str) -> int:
        """+1: the ratio is positive for some Delta (proven); -1: negative for every Delta of
        the scope (proven); 0: undecided."""
        if self.feasible:
            return 1
        proof = self.signs.get(measure)
        return 0 if proof is None else proof.sign

    def nearest(self, delta) -> np.ndarray | None:
        """The proven-admissible Delta nearest ``delta`` (shape (1,) or (3,)), or None."""
        d = np.asarray(delta, dtype=float)
        return self.admissible.nearest(d[: self.admissible.bounds.shape[0]])

    def intervals(self) -> str:
        """The admissible set in words: ``[0.025, 0.040]`` intervals for a scalar Delta, a
        count and volume of boxes per freedom."""
        adm = self.admissible
        if not adm.feasible:
            return "none proven"
        if adm.bounds.shape[0] == 1:
            return ", ".join(f"[{b[0, 0]:.4f}, {b[0, 1]:.4f}]" for b in adm.admissible[:8]) + (
                f" and {len(adm.admissible) - 8} more" if len(adm.admissible) > 8 else ""
            )
        box = adm.admissible[0]
        return (
            f"{len(adm.admissible)} box(es) proven, e.g. z [{box[0, 0]:.3f}, {box[0, 1]:.3f}] x "
            f"alpha [{box[1, 0]:.3f}, {box[1, 1]:.3f}] x beta [{box[2, 0]:.3f}, "
            f"{box[2, 1]:.3f}]" + ("" if adm.measure("undecided") == 0 else " (search stopped)")
        )


def check_endpoint(
    problem: Problem, name: str, pose: np.ndarray, per_freedom: bool = False
) -> EndpointReport:
    """Check one end at the problem's Delta, and prove which Deltas make it singularity-free
    (a scalar Delta: the whole interval mapped; per freedom: until a box is proven, or, if
    none is, the whole box searched)."""
    robot, m = problem.robot, problem.margins
    pose = np.asarray(pose, dtype=float)
    at_delta = check_poses(problem, pose[None, :], problem.delta[None, :])
    limits = {
        "lo_legs": robot.leg_min + m.stroke,
        "hi_legs": robot.leg_max - m.stroke,
        "eps_hex": m.det_hex_ratio,
        "eps_tri": m.det_tri_ratio,
    }
    if problem.force_limits is not None:
        limits.update(force_caps=problem.force_limits, load=problem.load)
    limits.update(joint_limits=problem.joint_limits, clearance=problem.clearance_limit)
    dset = delta_admissible_set(
        robot,
        pose,
        **limits,
        delta_bounds=problem.delta_bounds,
        per_freedom=per_freedom,
        stop_when_feasible=per_freedom,
    )
    signs = {}
    if not dset.feasible:
        for measure in ("det_hex_ratio", "det_tri_ratio"):
            signs[measure] = prove_ratio_negative(
                robot, pose, measure, delta_bounds=problem.delta_bounds, per_freedom=per_freedom
            )
    return EndpointReport(name, pose, at_delta, dset, signs)


@dataclass(frozen=True)
class Feasibility:
    """Both ends checked, and whether the problem is proven infeasible (and why).

    Attributes
    ----------
    start, goal : EndpointReport
    proven_infeasible : bool
        Proven: no singularity-free path exists for any Delta of ``scope``.
    reason : str
        The proof, stating its scope.
    per_freedom : bool
    scope : str
        E.g. ``scalar Delta in [0, 1]``.
    """

    start: EndpointReport
    goal: EndpointReport
    proven_infeasible: bool
    reason: str
    per_freedom: bool
    scope: str


_CACHE: OrderedDict = OrderedDict()
_CACHE_SIZE = 32


def check_endpoints(problem: Problem, per_freedom: bool = False) -> Feasibility:
    """Check start and goal; prove whether no singularity-free path can exist.

    The result is cached per problem object and scope (every planner asks the same).

    Raises
    ------
    InputError
        ``problem`` is not a Problem.
    """
    require_problem(problem)
    key = (id(problem), bool(per_freedom))
    hit = _CACHE.get(key)
    if hit is not None and hit[0] is problem:
        return hit[1]
    feas = _check_endpoints(problem, bool(per_freedom))
    _CACHE[key] = (problem, feas)
    while len(_CACHE) > _CACHE_SIZE:
        _CACHE.popitem(last=False)
    return feas


def _check_endpoints(problem: Problem, per_freedom: bool) -> Feasibility:
    s = check_endpoint(problem, "start", problem.start, per_freedom)
    g = check_endpoint(problem, "goal", problem.goal, per_freedom)
    scope = scope_of(problem, per_freedom)
    reasons = []
    for measure in ("det_hex_ratio", "det_tri_ratio"):
        ss, gs = s.sign(measure), g.sign(measure)
        if -1 in (ss, gs):
            neg = [e.name for e, sign in ((s, ss), (g, gs)) if sign < 0]
            pos = [e.name for e, sign in ((s, ss), (g, gs)) if sign > 0]
            if pos:
                reasons.append(
                    f"{measure} changes sign between start and goal (proven negative at the "
                    f"{neg[0]} for every {scope}, positive at the {pos[0]}): every path "
                    "crosses det = 0, a singularity"
                )
            else:
                where = " and ".join(neg)
                reasons.append(
                    f"{measure} is proven negative at the {where} for every {scope}: beyond "
                    "a singularity from home's assembly mode"
                )
    for end in (s, g):
        if end.admissible.proven_empty and not any(end.name in r for r in reasons):
            parts = ", ".join(
                f"{what} on {100 * share:.1f} %"
                for what, share in end.admissible.exclusion_summary().items()
            )
            reasons.append(
                f"the {end.name} breaks the singularity-free condition for every {scope} "
                f"(proven): {parts}"
            )
    return Feasibility(
        start=s,
        goal=g,
        proven_infeasible=bool(reasons),
        reason="; ".join(reasons),
        per_freedom=per_freedom,
        scope=scope,
    )


def scalar_verdict(problem: Problem) -> Feasibility:
    """The endpoint check of a planner with a scalar Delta (nominal, greedy). When it proves
    the problem infeasible, the per-freedom Delta set is searched too: the verdict then
    covers every per-freedom Delta, or says that a per-freedom Delta is not ruled out."""
    feas = check_endpoints(problem, per_freedom=False)
    if not feas.proven_infeasible:
        return feas
    full = check_endpoints(problem, per_freedom=True)
    if full.proven_infeasible:
        return full
    return dataclasses.replace(
        feas,
        reason=feas.reason + "; a per-freedom Delta is not ruled out (the optimal planner "
        "tries one)",
    )
