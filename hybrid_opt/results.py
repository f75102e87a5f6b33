"""What planners return: a status and a reason, the path, its certificate and its metrics.

A planner never returns a bare ``None``: :class:`PlanResult` always holds a :class:`Status`
and, unless certified, the reason (which leg or measure, where).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from enum import StrEnum
from typing import TYPE_CHECKING, Any

import numpy as np

from hybrid_opt.certify import Certificate
from hybrid_opt.output import _jsonable
from hybrid_opt.path import PlannedPath

if TYPE_CHECKING:
    from hybrid_opt.problem import Problem

__all__ = ["Metrics", "PlanResult", "PlannerInfo", "Status"]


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
        return _jsonable(dataclasses.asdict(self))


@dataclass(frozen=True)
class Metrics:
    """Summary figures of a planned path (MODEL.md ``summary.json``); mm, rad, s.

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

    def to_dict(self) -> dict[str, Any]:
        """The mapping of ``summary.json``'s ``results[method]`` (the planner's facts last)."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "info"}
        out["status"] = str(self.status)
        return {**out, **self.info}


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
        """Summary metrics of the result (MODEL.md ``summary.json``); mm, rad, s."""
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
