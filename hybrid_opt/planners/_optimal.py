"""The optimal planner: the paper's greedy loops recast as one CasADi NLP, solved by IPOPT.

The NLP itself (variables, constraints, cache, solver) is :mod:`optimal_nlp`; this module
seeds it, runs it and certifies what it returns. After each solve the path is re-checked
densely (:func:`~hybrid_opt.certify.certify_path`); if it fails between points, the worst u of
each broken run is added as a constraint point and the NLP re-solved, warm-started from the
previous round's splines, at most ``optimal.max_rounds`` times. If IPOPT fails from the
nominal seed, the planner tries again from the greedy path. Where the robot has joint limits
or a leg diameter, the NLP constrains the joints and leg pairs near their limits
(:data:`ROW_BAND`) at the seed, and each round adds those the dense check finds near or
broken; the certificate covers all 18 of each.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from hybrid_opt.certify import Certificate, PoseCheck, certify_path, check_poses
from hybrid_opt.errors import InputError
from hybrid_opt.paths import (
    BumpPiece,
    OffsetFunction,
    PathEnclosure,
    PlannedPath,
    PPolyPiece,
    ProductPiece,
    SplineFunction,
    bspline_basis,
    bump_polynomial,
    nominal_of,
    nominal_piece_of,
    offset_basis,
    offset_path,
    polynomial_piece,
    rebuildable,
    sample_u,
)
from hybrid_opt.planners._endpoints import Feasibility, check_endpoints
from hybrid_opt.planners._nominal import infeasible_result
from hybrid_opt.planners._optimal_nlp import Seed, Structure, get_nlp, robot_fingerprint
from hybrid_opt.problem import require_problem
from hybrid_opt.results import PlannerInfo, PlanResult, Status

if TYPE_CHECKING:
    from hybrid_opt.problem import Problem

__all__ = [
    "OBJECTIVES",
    "ObjectiveInfo",
    "OptimalInfo",
    "SolveRound",
    "plan_optimal",
    "spline_path",
]

#: the objectives of the optimal planner (docs/planners.md)
OBJECTIVES = ("smooth", "margin", "fast")


@dataclass(frozen=True)
class SolveRound:
    """One certification round: IPOPT on a set of constraint points, then the dense check."""

    points: int
    ipopt_status: str
    iterations: int
    solve_time_s: float
    build_time_s: float
    certified: bool
    #: IPOPT started from the previous round's primal and dual solution
    warm: bool = False


@dataclass(frozen=True)
class ObjectiveInfo(PlannerInfo):
    """The objective the optimal planner was asked for and the split factor it used
    (``delta_mode``: ``scalar`` or ``per_freedom``): all it reports for a problem proven
    infeasible before any solve."""

    objective: str = "smooth"
    delta_mode: str = "scalar"


@dataclass(frozen=True)
class OptimalInfo(ObjectiveInfo):
    """What the optimal planner did: its objective and seeds, every round, IPOPT's last
    status, the total iterations, the constraint points of the last round and the control
    points of its splines (``c_delta`` (n_delta, 1 or 3), ``c_off`` (n_off, 3) mm)."""

    seed: str = "nominal"
    rounds: list[SolveRound] = field(default_factory=list)
    seeds_tried: list[str] = field(default_factory=list)
    ipopt_status: str | None = None
    iterations: int = 0
    constraint_points: int = 0
    c_delta: list = field(default_factory=list)
    c_off: list = field(default_factory=list)
    #: with ``delta_per_freedom: auto``, what the scalar Delta gave before the per-freedom one
    scalar_attempt: str = ""
    #: the joints (1..18, order of :data:`~hybrid_opt.kinematics.JOINT_NAMES`) and leg pairs
    #: (1..18, order of :data:`~hybrid_opt.kinematics.PAIRS`) the last round's NLP constrained;
    #: None (and left out of the summary) where the robot has no joint limits / leg diameter
    joint_rows: list | None = None
    clearance_rows: list | None = None

    def to_dict(self) -> dict:
        out = super().to_dict()
        for name in ("joint_rows", "clearance_rows"):
            if out.get(name) is None:
                out.pop(name, None)
        return out


@dataclass(frozen=True)
class _Outcome:
    """What the rounds from one seed came to."""

    status: Status
    reason: str
    path: PlannedPath
    certificate: Certificate
    seed: Seed
    points: np.ndarray
    rounds: list[SolveRound]
    #: the joint and leg-pair rows (0-based) of the last round's NLP
    rows: tuple[tuple[int, ...], tuple[int, ...]] = ((), ())


@rebuildable
def spline_path(
    problem: Problem,
    c_delta: np.ndarray,
    c_off: np.ndarray,
    samples: int | None = None,
    method: str = "optimal",
) -> PlannedPath:
    """The path of the optimal planner's variables, at the problem's samples."""
    delta_fn = SplineFunction(np.asarray(c_delta, dtype=float))
    zeros = problem.via_u  # a task segment's offset vanishes at its pass-through waypoints
    offset_fn = OffsetFunction(np.asarray(c_off, dtype=float), zeros)
    inner = PPolyPiece.from_control_points(np.asarray(c_off, dtype=float))
    if zeros:
        offset_piece = ProductPiece(polynomial_piece(bump_polynomial(zeros).coef), inner)
    else:
        offset_piece = BumpPiece(inner)

    def delta(uu, k):
        d = delta_fn(uu, k)
        return d if d.shape[1] == 3 else np.repeat(d, 3, axis=1)

    enclosure = PathEnclosure(
        problem.start,
        problem.goal,
        PPolyPiece.from_control_points(np.asarray(c_delta, dtype=float)),
        offset_piece,
        nominal=nominal_piece_of(problem),
    )
    u = sample_u(samples or problem.samples)
    return offset_path(problem, method, u, offset_fn, delta, enclosure=enclosure)


def plan_optimal(problem: Problem, objective: str | None = None) -> PlanResult:
    """Solve the optimal planner's NLP and certify its path; re-solve with added points where
    certification fails (the dense check, or the proof between its points).

    ``optimal.delta_per_freedom: auto`` (the default) tries the paper's scalar Delta first
    and, if that is proven infeasible at an end or gives no certified path (IPOPT failing
    from both seeds), a per-freedom Delta; ``true`` / ``false`` use one of them only.

    Parameters
    ----------
    problem : Problem
    objective : {"smooth", "margin", "fast"}, optional
        Overrides the problem's objective; the result is then named ``optimal_<objective>``.

    Raises
    ------
    InputError
        ``problem`` is not a Problem, or an unknown objective.
    """
    require_problem(problem)
    t0 = time.perf_counter()
    objective = objective or problem.objective
    if objective not in OBJECTIVES:
        raise InputError(f"objective: must be one of {', '.join(OBJECTIVES)}, got {objective!r}")
    method = "optimal" if objective == problem.objective else f"optimal_{objective}"
    choice = problem.optimal.delta_per_freedom
    modes = [False, True] if choice == "auto" else [bool(choice)]
    fixed = problem.delta_start
    if fixed is not None and len(set(fixed)) > 1:  # a per-freedom Delta to continue from
        modes = [True]
    notes: list[str] = []
    result = None
    for per_freedom in modes:
        mode = "per_freedom" if per_freedom else "scalar"
        feas = check_endpoints(problem, per_freedom=per_freedom)
        if feas.proven_infeasible:
            info = ObjectiveInfo(objective, mode)
            result = infeasible_result(problem, method, feas, t0, info)
        else:
            result = _plan(problem, objective, method, per_freedom, feas, t0)
            if result.certified:
                break
        notes.append(f"{mode} Delta: {result.status}: {result.reason}")
    if len(notes) > 1 and result.status is not Status.INFEASIBLE:  # say what each mode gave
        reason = "; then ".join(notes)
        result = dataclasses.replace(result, reason=reason)
    elif len(notes) == 1 and len(modes) > 1 and result.certified:
        result = dataclasses.replace(
            result, info=dataclasses.replace(result.info, scalar_attempt=notes[0])
        )
    if choice is False and result.status is Status.FAILED:
        result = dataclasses.replace(
            result,
            reason=result.reason
            + "; a per-freedom Delta may get through: set optimal.delta_per_freedom: auto",
        )
    return dataclasses.replace(result, solve_time_s=time.perf_counter() - t0)


def _plan(
    problem: Problem, objective: str, method: str, per_freedom: bool, feas: Feasibility, t0
) -> PlanResult:
    """The rounds from each seed (the requested one, then the greedy path's if IPOPT fails
    from the nominal seed) with a scalar or per-freedom Delta."""
    opt = problem.optimal
    nd = 3 if per_freedom else 1
    rounds: list[SolveRound] = []
    seeds = [opt.seed] + (["greedy"] if opt.seed == "nominal" else [])
    tried = []
    for seed in seeds:
        tried.append(seed)
        out = _solve_rounds(problem, objective, method, _seed(problem, seed, feas, nd), per_freedom)
        rounds += out.rounds
        if out.status is not Status.FAILED:
            break
    reason = out.reason
    if out.status is Status.FAILED and len(seeds) > 1:
        reason += f" (from each seed: {', '.join(seeds)})"
    info = OptimalInfo(
        objective=objective,
        delta_mode="per_freedom" if per_freedom else "scalar",
        seed=opt.seed,
        rounds=rounds,
        seeds_tried=tried,
        ipopt_status=rounds[-1].ipopt_status,
        iterations=sum(r.iterations for r in rounds),
        constraint_points=len(out.points),
        c_delta=np.asarray(out.seed.c_delta).tolist(),
        c_off=np.asarray(out.seed.c_off).tolist(),
        joint_rows=None if problem.joint_limits is None else [k + 1 for k in out.rows[0]],
        clearance_rows=(None if problem.clearance_limit is None else [k + 1 for k in out.rows[1]]),
    )
    elapsed = time.perf_counter() - t0
    return PlanResult(method, out.status, reason, out.path, out.certificate, elapsed, info)


def _seed_from_path(path: PlannedPath, n_delta: int, n_off: int, nd: int, problem: Problem):
    """Least-squares control points that reproduce a (greedy) path's Delta and offsets."""
    u = path.u
    b = bspline_basis(u, n_delta)
    d = path.deltas[:, :nd]
    c_delta = np.clip(np.linalg.lstsq(b, d, rcond=None)[0], *problem.delta_bounds)
    off = path.poses[:, :3] - nominal_of(problem).poses(u)[:, :3]
    phi = offset_basis(u, n_off, 0, problem.via_u)
    bound = problem.detour.max_offset
    c_off = np.clip(np.linalg.lstsq(phi, off, rcond=None)[0], -bound, bound)
    return Seed(c_delta, c_off)


def _seed(problem: Problem, seed: str, feas: Feasibility, nd: int) -> Seed:
    """Initial control points. ``nominal``: no offset, and Delta blended linearly from the
    admissible Delta nearest the problem's at the start to the one at the goal (the
    problem's Delta itself where it works); ``greedy``: a least-squares fit to the greedy
    path (its best attempt when it fails)."""
    opt = problem.optimal
    if seed == "greedy":
        from hybrid_opt.planners._greedy import plan_greedy

        g = plan_greedy(problem)
        return _seed_from_path(
            g.path, opt.delta_control_points, opt.offset_control_points, nd, problem
        )
    ends = [_inside(end, problem.delta[:nd], problem) for end in (feas.start, feas.goal)]
    if problem.delta_start is not None:  # a task segment continues its predecessor's Delta
        ends[0] = np.asarray(problem.delta_start, dtype=float)[:nd]
    w = np.linspace(0.0, 1.0, opt.delta_control_points)[:, None]
    c_delta = (1 - w) * ends[0][None, :] + w * ends[1][None, :]
    return Seed(c_delta, np.zeros((opt.offset_control_points, 3)))


def _inside(end, delta: np.ndarray, problem: Problem) -> np.ndarray:
    """The proven-admissible Delta nearest ``delta`` at an end, moved up to 0.005 of the
    Delta range into its box (a seed on the boundary of the admissible set is a poor start),
    or ``delta`` itself when none is proven (the solve then says where it breaks)."""
    adm = end.admissible
    near = end.nearest(delta)
    if near is None:
        return np.asarray(delta, dtype=float)
    boxes = adm.admissible
    k = int(np.argmin([np.sum((np.clip(near, b[:, 0], b[:, 1]) - near) ** 2) for b in boxes]))
    box = boxes[k]
    lo, hi = problem.delta_bounds
    pad = np.minimum(0.005 * (hi - lo), 0.25 * (box[:, 1] - box[:, 0]))
    return np.clip(near, box[:, 0] + pad, box[:, 1] - pad)


#: the ``smooth`` objective starts from every SUBSET_STRIDE-th sample as constraint points
#: (26 of 101); the certification rounds add the samples around each place the dense check
#: or the proof fails, and the last round has them all. (``margin`` and ``fast`` keep every
#: sample: their objective is measured at the points.)
SUBSET_STRIDE = 4
#: later rounds of the ``smooth`` and ``margin`` objectives start from the previous round's
#: primal and dual solution (``False``: from its splines only, with IPOPT's default
#: initialisation; the benchmark compares the two)
WARM_ROUNDS = True


def _initial_points(problem: Problem, objective: str) -> np.ndarray:
    samples = sample_u(problem.samples)
    if (
        objective != "smooth"
        or problem.samples < 4 * SUBSET_STRIDE
        or problem.optimal.max_rounds < 2  # no round left to add the rest
    ):
        return samples
    return np.union1d(samples[::SUBSET_STRIDE], samples[[0, -1]])


#: a joint (a leg pair) gets its rows in the NLP when its reserve at the seed's samples or at
#: a round's dense check is at most this: the angle within 25 % of its limit (``1 - theta /
#: max_angle``), the clearance within 25 % of the legs' diameter of its margin (the
#: normalised margins of :meth:`~hybrid_opt.certify.PoseCheck.worst`); or when the dense
#: check finds it broken. Rows are only added, round by round; the certificate checks all 36.
ROW_BAND = 0.25


def _rows_near(problem: Problem, chk: PoseCheck, violations=()) -> tuple[set[int], set[int]]:
    """The joints and leg pairs (0-based) within :data:`ROW_BAND` of their limits somewhere
    in ``chk`` (a value the model cannot give, nan, counts as at the limit), and those broken
    in ``violations`` (of a certificate's dense check)."""
    band = ROW_BAND
    joints = {v.leg - 1 for v in violations if v.measure == "joint_angle"}
    pairs = {v.leg - 1 for v in violations if v.measure == "clearance"}
    if chk.joint_angles is not None:
        limits = problem.joint_limits
        angles = np.where(np.isnan(chk.joint_angles), np.inf, chk.joint_angles)
        reserve = 1.0 - np.max(angles, axis=0) / limits
        # a joint set without a limit has pi: every angle is within it
        joints |= {int(k) for k in np.flatnonzero((reserve <= band) & (limits < np.pi))}
    if chk.clearances is not None:
        gap = np.where(np.isnan(chk.clearances), -np.inf, chk.clearances)
        reserve = (np.min(gap, axis=0) - chk.clearance_margin) / chk.diameter
        pairs |= {int(k) for k in np.flatnonzero(reserve <= band)}
    return joints, pairs


def _near(samples: np.ndarray, runs: list[tuple[float, float]]) -> np.ndarray:
    """The samples within one sample spacing of each run ``(u_from, u_to)``."""
    h = samples[1] - samples[0]
    keep = np.zeros(len(samples), dtype=bool)
    for lo, hi in runs:
        keep |= (samples >= lo - h * (1 + 1e-9)) & (samples <= hi + h * (1 + 1e-9))
    return samples[keep]


def _solve_rounds(
    problem: Problem, objective: str, method: str, seed: Seed, per_freedom: bool
) -> _Outcome:
    """Solve, certify, add the points where the dense re-check fails, re-solve from the
    previous round's primal and dual solution (IPOPT warm-started; cold again if a warm
    start fails)."""
    opt = problem.optimal
    samples = sample_u(problem.samples)
    points = _initial_points(problem, objective)
    subset = len(points) < len(samples)
    fp = robot_fingerprint(problem.robot)
    rounds: list[SolveRound] = []
    warm = None
    # the joint and clearance rows: those near their limits at the seed's samples
    joints: set[int] = set()
    pairs: set[int] = set()
    if problem.joint_limits is not None or problem.clearance_limit is not None:
        start = spline_path(problem, seed.c_delta, seed.c_off, method=method)
        joints, pairs = _rows_near(problem, check_poses(problem, *start.curve(samples)))

    def solve(points, seed, warm):
        st = Structure(
            fp,
            tuple(np.round(points, 12)),
            opt.delta_control_points,
            opt.offset_control_points,
            per_freedom,
            objective,
            opt.max_iter,
            problem.via_u,
            warm=warm is not None,
            statics=() if problem.force_limits is None else problem.load.statics_key(),
            joints=tuple(sorted(joints)),
            pairs=tuple(sorted(pairs)),
        )
        nlp, cached = get_nlp(problem.robot, st)
        run = nlp.solve(problem, seed, warm)
        return run, 0.0 if cached else nlp.build_time_s

    for k in range(opt.max_rounds):
        run, build = solve(points, seed, warm)
        started_warm = warm is not None
        if started_warm and not run.success:  # a warm start gone wrong: start cold
            rounds.append(_round(points, run, build, False, True))
            run, build = solve(points, seed, None)
            started_warm = False
        seed = run.seed
        path = spline_path(problem, seed.c_delta, seed.c_off, method=method)
        cert, dense = certify_path(problem, path)
        rounds.append(_round(points, run, build, cert.certified, started_warm))
        rows = (tuple(sorted(joints)), tuple(sorted(pairs)))
        if cert.certified:
            return _Outcome(Status.CERTIFIED, "", path, cert, seed, points, rounds, rows)
        if not run.success:
            sample_chk = check_poses(problem, *path.curve(points))
            viol = "; ".join(v.describe() for v in sample_chk.violations(points)[:3])
            reason = (
                f"IPOPT {run.status} after {run.iterations} iterations"
                + (f"; still violated: {viol}" if viol else "")
                + ("; certification: " + cert.reason() if not cert.certified else "")
            )
            return _Outcome(Status.FAILED, reason, path, cert, seed, points, rounds, rows)
        # where the dense check broke, or where the proof failed between its points
        new = [v.u_worst for v in cert.violations] + cert.unproven_u()
        if subset:
            runs = [(v.u_from, v.u_to) for v in cert.violations]
            runs += [(u, u) for u in cert.unproven_u()]
            new += list(_near(samples, runs))
            if k >= opt.max_rounds - 2:  # the last round has every sample
                new += list(samples)
        added = np.unique(np.concatenate([points, np.round(new, 12)]))
        # the rows of the joints and pairs the dense check found broken or near their limits
        near_joints, near_pairs = _rows_near(problem, dense, cert.violations)
        more_rows = not (near_joints <= joints and near_pairs <= pairs)
        joints, pairs = joints | near_joints, pairs | near_pairs
        if len(added) == len(points) and not more_rows:
            # nothing to add (Delta's bounds unproven, say): the same NLP again would give
            # the same path
            break
        points = added
        # the fast objective's rounds start from the splines alone: carried over, its
        # epigraph's multipliers made IPOPT slower (35 against 26 iterations on the paper's
        # example from 26 to 29 points; smooth 0 against 1, margin 0 against 6)
        warm = run if WARM_ROUNDS and objective != "fast" else None
    reason = "certification failed: " + cert.reason()
    return _Outcome(Status.NOT_CERTIFIED, reason, path, cert, seed, points, rounds, rows)


def _round(points, run, build: float, certified: bool, warm: bool) -> SolveRound:
    return SolveRound(
        points=len(points),
        ipopt_status=run.status,
        iterations=run.iterations,
        solve_time_s=run.time_s,
        build_time_s=build,
        certified=certified,
        warm=warm,
    )
