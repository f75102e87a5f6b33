"""The nominal path: the septic polynomial with the problem's constant Delta."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np

from hybrid_opt.certify import certify_path
from hybrid_opt.paths import (
    ConstantPiece,
    PathEnclosure,
    PlannedPath,
    nominal_piece_of,
    offset_path,
    rebuildable,
    sample_u,
)
from hybrid_opt.planners._endpoints import Feasibility, scalar_verdict
from hybrid_opt.problem import require_problem
from hybrid_opt.results import PlannerInfo, PlanResult, Status

if TYPE_CHECKING:
    from hybrid_opt.problem import Problem

__all__ = ["infeasible_result", "nominal_path", "plan_nominal"]


@rebuildable
def nominal_path(
    problem: Problem, samples: int | None = None, method: str = "nominal"
) -> PlannedPath:
    """The septic path (paper eqs. 15-17) at the problem's samples, constant Delta.

    ``method`` names the path (a planner that proves a problem infeasible returns it).

    Raises
    ------
    InputError
        ``problem`` is not a Problem.
    """
    require_problem(problem)
    delta = np.asarray(problem.delta, dtype=float)

    def offset(uu, k):
        return np.zeros((len(uu), 3))

    def deltas(uu, k):
        return np.tile(delta if k == 0 else np.zeros(3), (len(uu), 1))

    scalar = bool(np.all(delta == delta[0]))
    enclosure = PathEnclosure(
        problem.start,
        problem.goal,
        ConstantPiece(delta[:1] if scalar else delta),
        nominal=nominal_piece_of(problem),
    )
    u = sample_u(samples or problem.samples)
    return offset_path(problem, method, u, offset, deltas, enclosure=enclosure)


def infeasible_result(
    problem: Problem, method: str, feas: Feasibility, t0: float, info: PlannerInfo | None = None
) -> PlanResult:
    """The result of a planner that found the problem proven infeasible before searching:
    the nominal path (certified against, for the record) and the proof as the reason."""
    path = nominal_path(problem, method=method)
    cert, _ = certify_path(problem, path)
    return PlanResult(
        method,
        Status.INFEASIBLE,
        "proven infeasible: " + feas.reason,
        path,
        cert,
        time.perf_counter() - t0,
        info or PlannerInfo(),
    )


def plan_nominal(problem: Problem) -> PlanResult:
    """Certify (or not) the nominal path; proven infeasibility is reported as such.

    Raises
    ------
    InputError
        ``problem`` is not a Problem.
    """
    require_problem(problem)
    t0 = time.perf_counter()
    feas = scalar_verdict(problem)
    if feas.proven_infeasible:
        return infeasible_result(problem, "nominal", feas, t0)
    path = nominal_path(problem)
    cert, _ = certify_path(problem, path)
    elapsed = time.perf_counter() - t0
    if cert.certified:
        status, reason = Status.CERTIFIED, ""
    else:
        status, reason = Status.NOT_CERTIFIED, "nominal path breaks: " + cert.reason()
    return PlanResult("nominal", status, reason, path, cert, elapsed)
