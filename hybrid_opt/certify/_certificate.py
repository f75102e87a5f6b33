"""Certification: a planned path checked against the true model for every u.

Two stages. The dense check evaluates the condition at ``factor`` (10) times the planning
samples and names any violation where it occurs (u, leg or measure, value). A path that
passes it is then *proven*: :func:`~hybrid_opt.certify._path_proof.prove_path` bounds every
margin from below over every interval of that grid, in interval arithmetic with outward rounding
(bisecting where needed), along the planner's own curve (its
:class:`~hybrid_opt.paths.PathEnclosure`), and the split factor is proven within
``delta_bounds`` the same way, or where that is loose by the convex hull of its control
points (:mod:`hybrid_opt.certify._delta_hull`). "Certified" means both: proven for every u
in [0, 1].
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from hybrid_opt.certify._condition import PoseCheck, Violation, check_poses, violation_runs
from hybrid_opt.certify._delta_hull import hull_within
from hybrid_opt.certify._path_proof import PathProof, prove_path
from hybrid_opt.kinematics import DELTA_SLACK
from hybrid_opt.paths import PlannedPath, nominal_of, require_path
from hybrid_opt.problem import require_problem

if TYPE_CHECKING:
    from hybrid_opt.problem import Problem

__all__ = ["DENSE_FACTOR", "Certificate", "certify_path", "dense_u", "prove"]

#: mm: an offset computed exactly at detour.max_offset (a greedy via point) is not a breach
OFFSET_SLACK = 1e-9
#: the dense re-check uses at least this many times the planning samples
DENSE_FACTOR = 10


@dataclass(frozen=True)
class Certificate:
    """The outcome of certifying a path: its dense check and its proof.

    Attributes
    ----------
    certified : bool
        True only if every dense point is singularity-free with the margins, the offset
        within ``detour.max_offset``, and the proof holds for every u in [0, 1].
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
    proof : PathProof or None
        The interval proof over every u; None when it was not run (the dense check had
        already found a violation, or the path has no enclosure).
    delta_unproven : list of (float, float)
        Runs of u where Delta is not proven within ``delta_bounds``.
    skipped : str
        Why there is no proof (empty when there is one).
    max_force : list of float or None
        Largest static ``|f_k|`` of each leg over the dense grid, N; None without force
        limits.
    max_force_ratio : float or None
        Largest ``|f_k| / f_max_k`` over the dense grid and the nine legs.
    """

    certified: bool
    n_checked: int
    violations: list[Violation]
    worst: dict
    min_stroke_margin: float
    min_det_hex_ratio: float
    min_det_tri_ratio: float
    max_offset: float
    proof: PathProof | None = None
    delta_unproven: list = field(default_factory=list)
    skipped: str = ""
    max_force: list | None = None
    max_force_ratio: float | None = None
    #: the optional bounds of the condition present (``force``, ``joint_angle``,
    #: ``clearance``): the keys a certificate without a proof reports as None
    extra_bounds: tuple = ()

    def force_figures(self) -> dict:
        """``max_force_ratio`` and ``max_force`` (N) for ``summary.json``; empty without force
        limits (the summary then reads as it always did)."""
        if self.max_force is None:
            return {}
        return {"max_force_ratio": self.max_force_ratio, "max_force": self.max_force}

    def reason(self, limit: int = 3) -> str:
        """Empty when certified; the dense check's violations (where, which measure) when it
        found any; else what the proof could not show (``unproven: ...`` or ``violated at u
        = ...`` between the grid's points)."""
        if self.certified:
            return ""
        if self.violations:
            parts = [v.describe() for v in self.violations[:limit]]
            more = len(self.violations) - limit
            if more > 0:
                parts.append(f"and {more} more")
            return "; ".join(parts)
        if self.proof is None:
            return f"not proven: {self.skipped}"
        parts = [] if self.proof.proven else [self.proof.reason(limit)]
        parts += [
            f"unproven: Delta within delta_bounds on u in [{a:.4f}, {b:.4f}]"
            for a, b in self.delta_unproven[:limit]
        ]
        return "between the dense check's points: " + "; ".join(parts)

    def unproven_u(self) -> list[float]:
        """Where the proof failed: the worst violated u, or the middle and both ends of each
        unproven run (the optimal planner adds them as constraint points)."""
        out: list[float] = []
        if self.proof is not None:
            for spot in self.proof.unproven:
                if spot.violated and spot.u_violated is not None:
                    out.append(spot.u_violated)
                else:
                    out += [spot.u_lo, 0.5 * (spot.u_lo + spot.u_hi), spot.u_hi]
        for a, b in self.delta_unproven:
            out += [a, 0.5 * (a + b), b]
        return out

    def summary(self) -> dict:
        """The ``certificate`` mapping of ``summary.json``: the method, whether it is proven
        for every u, intervals, bisections, time and the smallest proven lower bound of each
        margin (limit subtracted: >= 0 when proven; None when there is no proof)."""
        if self.proof is None:
            return {
                "method": "interval_mean_value",
                "proven": False,
                "intervals": 0,
                "bisections": 0,
                "time_s": 0.0,
                "min_lower_bound": dict.fromkeys(
                    ("stroke", "det_hex_ratio", "det_tri_ratio", "offset", *self.extra_bounds)
                ),
                "skipped": self.skipped,
            }
        out = self.proof.to_dict("interval_mean_value")
        # the proof bounds |offset| by max_offset + OFFSET_SLACK (the dense check's slack);
        # the margin reported is to max_offset itself, so it never exceeds the true one
        lb = dict(out["min_lower_bound"])
        if lb.get("offset") is not None:
            lb["offset"] = lb["offset"] - OFFSET_SLACK
        out["min_lower_bound"] = lb
        out["proven"] = self.proof.proven and not self.delta_unproven
        out["delta_within_bounds"] = not self.delta_unproven
        return out


def dense_u(samples: int, factor: int = DENSE_FACTOR) -> np.ndarray:
    """A grid of ``(samples - 1) * factor + 1`` values of u that contains the samples."""
    return np.linspace(0.0, 1.0, (samples - 1) * factor + 1)


def certify_path(
    problem: Problem, path: PlannedPath, factor: int = DENSE_FACTOR
) -> tuple[Certificate, PoseCheck]:
    """Re-check a path against the true model at ``factor`` times its samples: the
    singularity-free condition, and the position offset from the nominal path within
    ``detour.max_offset``.

    Returns the certificate and the dense :class:`PoseCheck` (for plots and metrics).

    Raises
    ------
    InputError
        ``problem`` is not a Problem or ``path`` not a PlannedPath.
    """
    require_problem(problem)
    require_path(path)
    u = dense_u(len(path.u), factor)
    poses, deltas = path.curve(u)
    chk = check_poses(problem, poses, deltas)
    offset = np.linalg.norm(poses[:, :3] - nominal_of(problem).poses(u)[:, :3], axis=1)
    # 1e-9 mm: the offset of a path at max_offset is computed, not exact
    off_viol = violation_runs(
        "offset", None, offset, problem.detour.max_offset + OFFSET_SLACK, True, u
    )
    violations = sorted(chk.violations(u) + off_viol, key=lambda v: (v.u_from, v.measure))
    dense_ok = chk.all_ok and not off_viol
    proof, delta_unproven, skipped = None, [], ""
    if not dense_ok:
        skipped = "the dense check found a violation"
    elif path.enclosure is None:
        skipped = f"the {path.method} path has no enclosure for the interval proof"
    else:
        proof = prove(problem, path, u)
        delta_unproven = _delta_unproven(problem, path, u)
    proven = proof is not None and proof.proven and not delta_unproven
    forces = {}
    if chk.forces is not None:
        size = chk.force_magnitudes()
        peak = np.max(size, axis=0)
        f_max = problem.robot.f_max
        forces = {
            "max_force": [float(x) for x in peak],
            "max_force_ratio": float(np.max(peak / f_max)),
        }
    cert = Certificate(
        certified=dense_ok and proven,
        n_checked=len(u),
        violations=violations,
        worst=chk.worst(u),
        min_stroke_margin=float(np.min(chk.stroke_margin)),
        min_det_hex_ratio=float(np.min(chk.det_hex_ratio)),
        min_det_tri_ratio=float(np.min(chk.det_tri_ratio)),
        max_offset=float(np.max(offset)),
        proof=proof,
        delta_unproven=delta_unproven,
        skipped=skipped,
        extra_bounds=tuple(
            name
            for name, given in (
                ("force", chk.forces is not None),
                ("joint_angle", chk.joint_angles is not None),
                ("clearance", chk.clearances is not None),
            )
            if given
        ),
        **forces,
    )
    return cert, chk


def prove(problem: Problem, path: PlannedPath, u_edges: np.ndarray) -> PathProof:
    """The interval proof of a path's singularity-free condition and offset bound for every u
    of ``[u_edges[0], u_edges[-1]]`` (see :func:`hybrid_opt.certify._path_proof.prove_path`)."""
    robot, m = problem.robot, problem.margins
    with np.errstate(invalid="ignore", over="ignore"):  # inf * 0 is "no information" here
        return _prove(problem, path, u_edges, robot, m)


def _prove(problem: Problem, path: PlannedPath, u_edges, robot, m) -> PathProof:
    return prove_path(
        robot,
        path.enclosure,
        u_edges,
        lo_legs=robot.leg_min + m.stroke,
        hi_legs=robot.leg_max - m.stroke,
        eps_hex=m.det_hex_ratio,
        eps_tri=m.det_tri_ratio,
        max_offset=problem.detour.max_offset + OFFSET_SLACK,  # as the dense check's bound
        force_caps=problem.force_limits,
        load=problem.load if problem.force_limits is not None else None,
        joint_limits=problem.joint_limits,
        clearance=problem.clearance_limit,
    )


def _delta_unproven(problem: Problem, path: PlannedPath, u: np.ndarray) -> list:
    """Runs of u where Delta is not proven within ``delta_bounds`` (with rounding slack): by
    the interval enclosure of Delta over each interval of the grid, and where that leaves
    the bounds, by the convex hull of its control points (:mod:`._delta_hull`)."""
    enc = path.enclosure
    edges = np.union1d(u, enc.breakpoints[(enc.breakpoints > u[0]) & (enc.breakpoints < u[-1])])
    a, b = edges[:-1], edges[1:]
    val, _ = enc.delta.enclose(a, b)
    lo, hi = problem.delta_bounds
    bad = np.any(val.lo < lo - DELTA_SLACK, axis=1) | np.any(val.hi > hi + DELTA_SLACK, axis=1)
    if bad.any():
        bad[bad] = ~hull_within(enc.delta, a[bad], b[bad], (lo, hi))
    if not bad.any():
        return []
    idx = np.flatnonzero(bad)
    runs = np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1)
    return [(float(a[r[0]]), float(b[r[-1]])) for r in runs]
