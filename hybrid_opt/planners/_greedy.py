"""The paper's greedy planner: the serial split-factor search and the detour via points.

The planner walks the septic path sample by sample. At each sample it keeps the previous
sample's Delta if the pose is singularity-free with it; otherwise (**serial method**) it takes
the admissible Delta nearest the previous one that repairs the pose; if none does
(**detour method**), it moves the position to a via pose, trying offsets of growing size
``step, 2 step, ... <= detour.max_offset`` along +x, -x, +y, -y, +z, -z at each size (the
paper's x, then y, then z), each with the serial search. Orientation stays nominal.

Between samples the path is defined by linear interpolation of Delta and of the position
offset; every accepted sample is checked together with its segment from the previous sample
at the certification's density, so the certificate of the whole path is a re-check, not a
formality. Delta is scalar (the paper's). Where a sample cannot be repaired, the result is a
failure that names u and the reason.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from hybrid_opt.certify import DENSE_FACTOR, certify_path, check_poses
from hybrid_opt.paths import (
    ClampedCubic,
    PathEnclosure,
    PlannedPath,
    PPolyPiece,
    nominal_of,
    nominal_piece_of,
    offset_path,
    rebuildable,
    sample_u,
)
from hybrid_opt.planners._endpoints import scalar_verdict
from hybrid_opt.planners._nominal import infeasible_result
from hybrid_opt.problem import require_problem
from hybrid_opt.results import PlannerInfo, PlanResult, Status

if TYPE_CHECKING:
    from hybrid_opt.certify import Certificate
    from hybrid_opt.problem import Problem

__all__ = [
    "SPLINE_ROUNDS",
    "GreedyInfo",
    "GreedySpline",
    "detour_offsets",
    "piecewise_linear_path",
    "plan_greedy",
    "smoothed_greedy_path",
    "timed_greedy_path",
]

#: resolution of the serial search of Delta within delta_bounds
DELTA_STEPS = 201


@dataclass(frozen=True)
class GreedyInfo(PlannerInfo):
    """What the greedy walk did: how many segments the interval proof rejected (the walk
    resumed there), how many samples the serial method repaired, how many took a detour,
    and the first u of each (None when there was none)."""

    proof_rejections: int = 0
    serial_repairs: int = 0
    detour_samples: int = 0
    first_repair_u: float | None = None
    first_detour_u: float | None = None


@rebuildable
def piecewise_linear_path(problem: Problem, method: str, u, offsets, deltas) -> PlannedPath:
    """A path whose offsets (N, 3) mm and Deltas (N, 3) are linear between samples u (N,)."""
    u = np.asarray(u, dtype=float)
    offsets = np.asarray(offsets, dtype=float)
    deltas = np.asarray(deltas, dtype=float)

    def linear(values):
        def f(uu, k):  # k is always 0: the path is not differentiable at its samples
            return np.column_stack([np.interp(uu, u, values[:, j]) for j in range(3)])

        return f

    scalar = bool(np.all(deltas == deltas[:, :1]))
    enclosure = PathEnclosure(
        problem.start,
        problem.goal,
        PPolyPiece.linear(u, deltas[:, :1] if scalar else deltas),
        PPolyPiece.linear(u, offsets),
        nominal=nominal_piece_of(problem),
    )
    return offset_path(
        problem, method, u, linear(offsets), linear(deltas), False, enclosure=enclosure
    )


def detour_offsets(max_offset: float, step: float) -> np.ndarray:
    """Via-point offsets in the paper's order, shape (M, 3), mm: size grows, x then y then z."""
    sizes = np.arange(1, int(np.floor(max_offset / step + 1e-9)) + 1) * step
    dirs = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
    if len(sizes) == 0:
        return np.zeros((0, 3))
    return (sizes[:, None, None] * dirs[None, :, :]).reshape(-1, 3)


class _Walker:
    """State of the greedy walk: the accepted samples so far."""

    def __init__(self, problem: Problem, u: np.ndarray):
        self.problem = problem
        self.u = u
        self.nominal = nominal_of(problem).poses(u)
        lo, hi = problem.delta_bounds
        self.grid = np.linspace(lo, hi, DELTA_STEPS)
        self.offsets = np.zeros((len(u), 3))
        self.deltas = np.zeros(len(u))
        self.sub = np.linspace(0.0, 1.0, DENSE_FACTOR + 1)[1:]  # segment points, end included
        self.serial_samples: list[float] = []
        self.detour_samples: list[float] = []
        #: samples at a waypoint (the ends, and a task segment's pass-through waypoints), where
        #: the robot must be exactly: never detoured
        self.kept = {0, len(u) - 1} | {round(x * (len(u) - 1)) for x in problem.via_u}
        #: sample -> (offset, Delta) choices whose segment the interval proof rejected
        self.banned: dict[int, list[tuple[np.ndarray, float]]] = {}

    def walk(self, start: int, prev: float) -> tuple[int | None, float]:
        """Walk from sample ``start`` (the samples before it kept); returns the sample that
        could not be repaired (or None) and the last Delta."""
        keep = self.u[start] if start < len(self.u) else np.inf
        self.serial_samples = [x for x in self.serial_samples if x < keep]
        self.detour_samples = [x for x in self.detour_samples if x < keep]
        for k in range(start, len(self.u)):
            found = self.step(k, prev)
            if found is None:
                return k, prev
            self.offsets[k], self.deltas[k] = found
            prev = found[1]
        return None, prev

    def _try(self, k: int, offset: np.ndarray, deltas: np.ndarray) -> float | None:
        """The first Delta of ``deltas`` (ordered by preference) that makes sample k and its
        segment from sample k-1 singularity-free with ``offset``; None if none does."""
        pb = self.problem
        pose = self.nominal[k].copy()
        pose[:3] += offset
        chk = check_poses(pb, np.repeat(pose[None], len(deltas), axis=0), deltas)
        good = deltas[chk.ok]
        for off, d in self.banned.get(k, []):  # segments the proof could not certify
            if np.array_equal(off, offset):
                good = good[good != d]
        if len(good) == 0:
            return None
        if k == 0:
            return float(good[0])
        # segment check: linear interpolation from sample k-1, at the certification density
        u0, u1 = self.u[k - 1], self.u[k]
        uu = u0 + (u1 - u0) * self.sub
        base = nominal_of(pb).poses(uu)
        off = self.offsets[k - 1][None] + self.sub[:, None] * (offset - self.offsets[k - 1])[None]
        base[:, :3] += off
        m = len(self.sub)
        poses = np.tile(base, (len(good), 1))
        seg_d = self.deltas[k - 1] + self.sub[None, :] * (good[:, None] - self.deltas[k - 1])
        seg = check_poses(pb, poses, seg_d.ravel())
        ok = seg.ok.reshape(len(good), m).all(axis=1)
        return float(good[np.argmax(ok)]) if ok.any() else None

    def ordered(self, around: float) -> np.ndarray:
        """The Delta grid (and ``around`` itself) ordered by distance from ``around``."""
        cand = np.concatenate([[around], self.grid])
        return cand[np.argsort(np.abs(cand - around), kind="stable")]

    def step(self, k: int, prev_delta: float) -> tuple[np.ndarray, float] | None:
        zero = np.zeros(3)
        # keep the previous Delta, then the serial method (nearest admissible Delta)
        d = self._try(k, zero, np.array([prev_delta]))
        if d is not None:
            return zero, d
        if k == 0 and self.problem.delta_start is not None:
            return None  # a task segment starts with the Delta its predecessor ended with
        d = self._try(k, zero, self.ordered(prev_delta))
        if d is not None:
            self.serial_samples.append(float(self.u[k]))
            return zero, d
        if k in self.kept:
            return None  # the start, the goal and pass-through waypoints: no detour there
        # detour: the previous via offset first (a detour in progress), then growing offsets
        cands = [self.offsets[k - 1]] if np.any(self.offsets[k - 1]) else []
        cands += list(detour_offsets(self.problem.detour.max_offset, self.problem.detour.step))
        for off in cands:
            d = self._try(k, off, self.ordered(prev_delta))
            if d is not None:
                self.detour_samples.append(float(self.u[k]))
                return np.asarray(off, dtype=float), d
        return None

    def failure_reason(self, k: int, prev_delta: float) -> str:
        pb = self.problem
        poses = np.repeat(self.nominal[k][None], len(self.grid), axis=0)
        chk = check_poses(pb, poses, self.grid)
        head = (
            f"at u = {self.u[k]:.3f} neither the serial method (Delta in "
            f"[{pb.delta_bounds[0]:g}, {pb.delta_bounds[1]:g}]) nor a detour up to "
            f"{pb.detour.max_offset:g} mm repairs the path"
        )
        if chk.ok.any():
            d = self.grid[chk.ok][np.argmin(np.abs(self.grid[chk.ok] - prev_delta))]
            off = self.offsets[k - 1]
            return (
                f"{head}: the pose itself is singularity-free (e.g. Delta = {d:.3f}), but every "
                f"segment from the previous via pose (offset {np.round(off, 2).tolist()} mm, "
                f"Delta = {prev_delta:.3f}) breaks the condition between samples; the greedy "
                "method does not revise earlier samples"
            )
        best = int(np.argmax(chk.stroke_margin_to_limits().min(axis=1)))
        single = check_poses(pb, self.nominal[k][None], [self.grid[best]])
        why = "; ".join(v.describe(where=False) for v in single.violations())
        return f"{head}: with the best Delta = {self.grid[best]:.3f} the pose breaks: {why}"


#: how often the walk may resume after the interval proof rejects one of its segments
PROOF_RETRIES = 50


def plan_greedy(problem: Problem) -> PlanResult:
    """Run the paper's greedy planner; the result is certified by :func:`certify`.

    Each accepted segment passes the dense check during the walk; the walked path is then
    proven for every u, and a segment the proof rejects (a breach between the dense
    points) is banned and the walk resumes from its sample with the next candidate, so the
    walk never keeps a segment it cannot prove.

    Raises
    ------
    InputError
        ``problem`` is not a Problem.
    """
    require_problem(problem)
    t0 = time.perf_counter()
    feas = scalar_verdict(problem)
    if feas.proven_infeasible:
        return infeasible_result(problem, "greedy", feas, t0)
    u = sample_u(problem.samples)
    walker = _Walker(problem, u)
    first = problem.delta if problem.delta_start is None else problem.delta_start
    start, prev, retries = 0, float(np.mean(first)), 0
    while True:
        failed_at, prev = walker.walk(start, prev)
        if failed_at is not None:
            # the best the planner had: accepted samples, then the last Delta on the path
            walker.deltas[failed_at:] = prev
        deltas = np.repeat(walker.deltas[:, None], 3, axis=1)
        path = piecewise_linear_path(problem, "greedy", u, walker.offsets, deltas)
        cert, _ = certify_path(problem, path)
        if failed_at is not None or cert.certified or cert.violations or cert.proof is None:
            break
        spots = [s for s in cert.proof.unproven] or None
        if spots is None or retries >= PROOF_RETRIES:
            break
        # the segment [u_{k-1}, u_k] holding the first unproven spot: ban its choice at k
        k = int(np.clip(np.searchsorted(u, spots[0].u_lo, side="right"), 1, len(u) - 1))
        walker.banned.setdefault(k, []).append((walker.offsets[k].copy(), walker.deltas[k]))
        start, prev, retries = k, float(walker.deltas[k - 1]), retries + 1
    elapsed = time.perf_counter() - t0
    info = GreedyInfo(
        proof_rejections=retries,
        serial_repairs=len(walker.serial_samples),
        detour_samples=len(walker.detour_samples),
        first_repair_u=walker.serial_samples[0] if walker.serial_samples else None,
        first_detour_u=walker.detour_samples[0] if walker.detour_samples else None,
    )
    if failed_at is not None:
        status, reason = Status.FAILED, walker.failure_reason(failed_at, prev)
        if walker.banned.get(failed_at):
            reason += (
                f" ({len(walker.banned[failed_at])} choice(s) here passed the dense check but "
                "the interval proof found their segment breaking the condition between points)"
            )
    elif not cert.certified:
        status, reason = Status.NOT_CERTIFIED, "certification failed: " + cert.reason()
    else:
        status, reason = Status.CERTIFIED, ""
    return PlanResult("greedy", status, reason, path, cert, elapsed, info)


@rebuildable
def smoothed_greedy_path(problem: Problem, path: PlannedPath, knots=None) -> PlannedPath:
    """The greedy samples joined by C2 cubic splines (zero slope at both ends), for timing.

    The greedy path itself is linear between samples, with kinks an actuator cannot follow
    at speed; a controller would interpolate its via points with splines. This is that
    interpolation, which must be certified again before it is timed (its splines can
    overshoot where the greedy Delta bends): :func:`timed_greedy_path` refines it until it
    is.

    Parameters
    ----------
    problem : Problem
    path : PlannedPath
        The greedy path: samples ``path.u`` (N,), offsets and Deltas linear between them.
    knots : array_like, shape (K,), optional
        Values of u strictly between samples where the spline also passes through the
        greedy polyline (its offset, mm, and Delta there).

    Returns
    -------
    PlannedPath
        Its ``u`` holds every breakpoint of the splines: the samples and ``knots``, sorted.
    """
    u = path.u
    offsets = path.poses[:, :3] - nominal_of(problem).poses(u)[:, :3]
    scalar = bool(np.all(path.deltas == path.deltas[:, :1]))
    deltas = path.deltas[:, :1] if scalar else path.deltas
    x, so, sd = u, offsets, deltas
    if knots is not None and len(knots):
        x = np.union1d(u, np.asarray(knots, dtype=float))

        def polyline(values):
            return np.column_stack([np.interp(x, u, values[:, j]) for j in range(values.shape[1])])

        so, sd = polyline(offsets), polyline(deltas)
    so, sd = ClampedCubic(x, so), ClampedCubic(x, sd)

    def delta(uu, k):
        d = sd(uu, k)
        return np.repeat(d, 3, axis=1) if scalar else d

    enclosure = PathEnclosure(
        problem.start,
        problem.goal,
        PPolyPiece.from_ppoly(sd),
        PPolyPiece.from_ppoly(so),
        nominal=nominal_piece_of(problem),
    )
    return offset_path(problem, path.method, x, so, delta, enclosure=enclosure)


#: rounds in which :func:`timed_greedy_path` adds points of the greedy polyline to the
#: spline where its certification fails (each round halves the knot spacing there)
SPLINE_ROUNDS = 10


@dataclass(frozen=True)
class GreedySpline:
    """The spline a certified greedy path is timed along (:func:`timed_greedy_path`).

    Attributes
    ----------
    path : PlannedPath
        The C2 spline through the greedy samples and the added points of the polyline.
    certificate : Certificate
        The spline's own certificate (:func:`~hybrid_opt.certify.certify_path`); the spline
        is timed only when it is certified.
    rounds : int
        Refinement rounds done (0: the spline through the samples alone is the answer).
    added : int
        Points of the greedy polyline added to the samples.
    """

    path: PlannedPath
    certificate: Certificate
    rounds: int
    added: int

    @property
    def certified(self) -> bool:
        return self.certificate.certified


def _failing_runs(cert: Certificate) -> list[tuple[float, float]]:
    """The runs of u where a certificate fails: dense violations, unproven or violated
    spots of the proof, Delta enclosures outside ``delta_bounds``."""
    runs = [(v.u_from, v.u_to) for v in cert.violations]
    if cert.proof is not None:
        runs += [(s.u_lo, s.u_hi) for s in cert.proof.unproven]
    return runs + [tuple(r) for r in cert.delta_unproven]


def _bisected(x: np.ndarray, runs: list[tuple[float, float]]) -> np.ndarray:
    """Midpoints of the intervals of the knots ``x`` (increasing) that meet one of ``runs``,
    and of the interval on each side of those: shape (K,)."""
    hit = np.zeros(len(x) - 1, dtype=bool)
    for a, b in runs:
        hit |= (x[1:] >= a) & (x[:-1] <= b)
    grown = hit.copy()
    grown[1:] |= hit[:-1]
    grown[:-1] |= hit[1:]
    return 0.5 * (x[:-1][grown] + x[1:][grown])


def timed_greedy_path(
    problem: Problem, path: PlannedPath, rounds: int = SPLINE_ROUNDS
) -> GreedySpline:
    """The C2 spline a certified greedy path is timed along, refined until it is certified.

    The spline through the greedy samples (:func:`smoothed_greedy_path`) may overshoot
    the polyline where the greedy Delta bends: the greedy path rides on a stroke limit
    after a serial repair, and the spline then breaks it between samples. Where the
    certification fails, the knot intervals there and their neighbours are bisected, the
    spline is made to pass through the polyline at the midpoints too, and it is certified
    again, at most ``rounds`` times. Each round halves the knot spacing there, and with it
    the spline's distance from the certified polyline; the answer is certified like every
    path (dense check and interval proof), never assumed.

    The result depends on the problem and the greedy samples only (the certificate is
    deterministic): the figures and ``verify`` rebuild the same curve.

    Parameters
    ----------
    problem : Problem
    path : PlannedPath
        The greedy path (linear between samples).
    rounds : int
        Refinement rounds at most.

    Returns
    -------
    GreedySpline
        The last spline and its certificate (not certified when the rounds ran out, or the
        certificate named no place to refine).
    """
    knots = np.zeros(0)
    done = 0
    while True:
        spline = smoothed_greedy_path(problem, path, knots)
        cert, _ = certify_path(problem, spline)
        runs = [] if cert.certified else _failing_runs(cert)
        if not runs or done >= rounds:
            return GreedySpline(spline, cert, done, len(knots))
        knots = np.union1d(knots, _bisected(spline.u, runs))
        done += 1
