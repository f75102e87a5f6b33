"""What planners and runs return: a status and a reason, the path, its certificate, its
metrics and its timing.

A planner never returns a bare ``None``: :class:`PlanResult` always holds a :class:`Status`
and, unless certified, the reason (which leg or measure, where).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from enum import StrEnum
from typing import TYPE_CHECKING, Any

import numpy as np

from hybrid_opt._runtime.jsonable import jsonable
from hybrid_opt.certify import Certificate
from hybrid_opt.paths import PlannedPath

if TYPE_CHECKING:
    from hybrid_opt.problem import Problem
    from hybrid_opt.timing import Profile

__all__ = [
    "MethodRun",
    "Metrics",
    "PlanResult",
    "PlannerInfo",
    "RunResult",
    "Status",
    "TimingOutcome",
]


class Status(StrEnum):
    """The outcome of a planner; the values are the strings of ``summary.json``."""

    #: the path passed certification
    CERTIFIED = "certified"
    #: a path was found but failed certification
    NOT_CERTIFIED = "not_certified"
    #: proven: no singularity-free path exists (the reason holds the proof and its scope)
    INFEASIBLE = "infeasible"
    #: the planner found no path (the reason says where and why)
    FAILED = "failed"


@dataclass(frozen=True)
class PlannerInfo:
    """Facts a planner reports beside its path (subclassed by the planners)."""

    def to_dict(self) -> dict[str, Any]:
        """The facts as the plain mapping written into ``summary.json``."""
        return jsonable(dataclasses.asdict(self))


@dataclass(frozen=True)
class Metrics:
    """Summary figures of a planned path (docs/model.md ``summary.json``); mm, rad, s.

    The minima and ``max_offset`` are over the certificate's dense grid; the steps are
    between consecutive planning samples; ``certificate`` is the proof over every u
    (:meth:`hybrid_opt.certify.Certificate.summary`); ``delta_mode`` is ``scalar`` or
    ``per_freedom``.
    """

    status: Status
    certified: bool
    reason: str
    min_stroke_margin: float
    min_det_hex_ratio: float
    min_det_tri_ratio: float
    max_offset: float
    max_delta_step: float
    max_leg_step: list[float]
    solve_time_s: float
    samples: int
    dense_points_checked: int
    worst: dict
    violations: list[dict]
    certificate: dict = field(default_factory=dict)
    delta_mode: str = "scalar"
    info: dict = field(default_factory=dict)
    #: ``max_force_ratio`` and ``max_force`` (N) over the dense grid, where the robot has
    #: force limits; empty otherwise
    forces: dict = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """The mapping of ``summary.json``'s ``results[method]`` (the planner's facts last)."""
        skip = ("info", "forces")
        fields = [f.name for f in dataclasses.fields(self) if f.name not in skip]
        out = {name: getattr(self, name) for name in fields}
        out["status"] = str(self.status)
        return {**out, **self.forces, **self.info}


@dataclass(frozen=True)
class PlanResult:
    """What a planner returns: always a status and a reason, never a bare ``None``.

    Attributes
    ----------
    method : str
    status : Status
    reason : str
        Empty when certified.
    path : PlannedPath
        The planner's path (for failures, the best it had; it is not certified).
    certificate : Certificate
    solve_time_s : float
    info : PlannerInfo
        Planner-specific facts (e.g. IPOPT's status and iterations).
    """

    method: str
    status: Status
    reason: str
    path: PlannedPath
    certificate: Certificate
    solve_time_s: float
    info: PlannerInfo = field(default_factory=PlannerInfo)

    @property
    def certified(self) -> bool:
        return self.status is Status.CERTIFIED and self.certificate.certified

    def metrics(self, problem: Problem) -> Metrics:
        """Summary metrics of the result (docs/model.md ``summary.json``); mm, rad, s."""
        p = self.path
        legs = problem.robot.leg_lengths(p.poses, p.deltas)
        c = self.certificate
        return Metrics(
            status=self.status,
            certified=self.certified,
            reason=self.reason,
            min_stroke_margin=c.min_stroke_margin,
            min_det_hex_ratio=c.min_det_hex_ratio,
            min_det_tri_ratio=c.min_det_tri_ratio,
            max_offset=c.max_offset,
            max_delta_step=float(np.max(np.abs(np.diff(p.deltas, axis=0)))),
            max_leg_step=[float(x) for x in np.max(np.abs(np.diff(legs, axis=0)), axis=0)],
            solve_time_s=self.solve_time_s,
            samples=len(p.u),
            dense_points_checked=c.n_checked,
            worst=c.worst,
            violations=[v.to_dict() for v in c.violations[:20]],
            certificate=c.summary(),
            delta_mode=self.delta_mode,
            info={k: v for k, v in self.info.to_dict().items() if k != "delta_mode"},
            forces=c.force_figures(),
        )

    @property
    def delta_mode(self) -> str:
        """``scalar`` or ``per_freedom``: the split factor the planner used (its proof's
        scope, for a problem proven infeasible)."""
        mode = getattr(self.info, "delta_mode", None)
        if mode:
            return mode
        enc = self.path.enclosure
        scalar = (
            enc.scalar_delta
            if enc is not None
            else bool(np.all(self.path.deltas == self.path.deltas[:, :1]))
        )
        return "scalar" if scalar else "per_freedom"


@dataclass(frozen=True)
class TimingOutcome:
    """Whether a result was timed: the verified profile, or why not.

    Attributes
    ----------
    attempted : bool
        False when timing was not asked for (``--no-timing``).
    profile : Profile or None
        The verified TOPP-RA profile; None when not timed (``note`` says why).
    note : str
        ``"ok"`` or ``"not timed: ..."``.
    path : PlannedPath or None
        The curve the profile was timed along (the planner's path, or the greedy samples'
        refined spline); None when not timed.
    """

    attempted: bool
    profile: Profile | None = None
    note: str = ""
    path: PlannedPath | None = None

    def to_dict(self) -> dict[str, Any]:
        """The timing entries of ``summary.json`` (durations None when not timed)."""
        out: dict[str, Any] = {
            "duration_s": None,
            "duration_naive_s": None,
            "duration_lower_bound_s": None,
        }
        if self.profile is not None:
            out.update(self.profile.summary())
        if self.attempted:
            out["timing"] = self.note
        return out


@dataclass(frozen=True)
class MethodRun:
    """One method's result, its metrics and its timing."""

    result: PlanResult
    metrics: Metrics
    timing: TimingOutcome

    def summary(self) -> dict[str, Any]:
        """``summary.json``'s ``results[method]``."""
        return {**self.metrics.to_dict(), **self.timing.to_dict()}


@dataclass(frozen=True)
class RunResult:
    """The outcome of :func:`run`: every method's result, metrics and timing, in order."""

    problem: Problem
    runs: dict[str, MethodRun] = field(default_factory=dict)

    @property
    def results(self) -> dict[str, PlanResult]:
        return {m: r.result for m, r in self.runs.items()}

    @property
    def profiles(self) -> dict[str, Profile]:
        return {m: r.timing.profile for m, r in self.runs.items() if r.timing.profile}

    def summaries(self) -> dict[str, dict[str, Any]]:
        return {m: r.summary() for m, r in self.runs.items()}
