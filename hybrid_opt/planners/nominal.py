"""The nominal path: the septic polynomial with the problem's constant Delta."""

from __future__ import annotations

import time

import numpy as np

from hybrid_opt.certify import PlannedPath, PlanResult, certify
from hybrid_opt.path import nominal_poses, sample_u
from hybrid_opt.planners.endpoints import check_endpoints


def nominal_path(problem, samples: int | None = None, method: str = "nominal") -> PlannedPath:
    """The septic path (paper eqs. 15-17) at the problem's samples, constant Delta.

    ``method`` names the path (a planner that proves a problem infeasible returns it).
    """
    u = sample_u(samples or problem.samples)
    delta = np.asarray(problem.delta, dtype=float)

    def curve(uu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        uu = np.asarray(uu, dtype=float)
        return nominal_poses(problem.start, problem.goal, uu), np.tile(delta, (len(uu), 1))

    def derivatives(uu: np.ndarray):
        uu = np.asarray(uu, dtype=float)
        zeros = np.zeros((len(uu), 3))
        poses, deltas = curve(uu)
        d1 = nominal_poses(problem.start, problem.goal, uu, 1)
        d2 = nominal_poses(problem.start, problem.goal, uu, 2)
        return np.hstack([poses, deltas]), np.hstack([d1, zeros]), np.hstack([d2, zeros])

    poses, deltas = curve(u)
    return PlannedPath(method, u, poses, deltas, curve, derivatives)


def plan_nominal(problem) -> PlanResult:
    """Certify (or not) the nominal path; proven infeasibility is reported as such."""
    t0 = time.perf_counter()
    feas = check_endpoints(problem)
    path = nominal_path(problem)
    cert, _ = certify(problem, path)
    elapsed = time.perf_counter() - t0
    if feas.proven_infeasible:
        status, reason = "infeasible", "proven infeasible: " + feas.reason
    elif cert.certified:
        status, reason = "certified", ""
    else:
        status, reason = "not_certified", "nominal path breaks: " + cert.reason()
    return PlanResult("nominal", status, reason, path, cert, elapsed)
