"""The validated plan problem: a frozen :class:`Problem` built from a problem file.

Lengths in mm, angles in rad, times in s; every field is validated as a problem file's, also
when a problem is built by hand or changed with :meth:`Problem.replace`.
"""

from __future__ import annotations

import dataclasses
import difflib
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel

from hybrid_opt.errors import ProblemFileError
from hybrid_opt.kinematics import Robot
from hybrid_opt.problem._fields import _pose, _scalar_or_three
from hybrid_opt.problem._messages import _plain, _validate
from hybrid_opt.problem._specs import (
    DetourSpec,
    MarginsSpec,
    OptimalSpec,
    ProblemSpec,
    TimingSpec,
)

__all__ = ["Problem"]


@dataclass(frozen=True, eq=False)
class Problem:
    """A plan problem, validated (docs/model.md's problem file), its sections kept as they are.

    Attributes
    ----------
    name : str
    robot : Robot
    start, goal : np.ndarray, shape (6,)
        End-effector poses relative to home, mm and rad.
    samples : int
        Planning samples along u in [0, 1].
    delta : np.ndarray, shape (3,)
        The problem's split factor (z, alpha, beta).
    delta_bounds : tuple of float
    margins : MarginsSpec
        ``det_hex_ratio``, ``det_tri_ratio`` (lower bounds of the ratios) and ``stroke`` (mm).
    detour : DetourSpec
        ``max_offset`` (mm, the paper's vartheta) and ``step`` (mm, the greedy detour's growth).
    timing : TimingSpec
        ``rate_hz`` and the problem's overrides of the actuator limits (see :attr:`v_max`).
    objective : str
    optimal : OptimalSpec
    source : str
        The file it came from (or ``"<inline>"``).
    spec : ProblemSpec
        The validated file, from which :meth:`replace` builds a changed copy.
    """

    name: str
    robot: Robot
    start: np.ndarray
    goal: np.ndarray
    samples: int
    delta: np.ndarray
    delta_bounds: tuple[float, float]
    margins: MarginsSpec
    detour: DetourSpec
    timing: TimingSpec
    objective: str
    optimal: OptimalSpec
    source: str = "<inline>"
    via: tuple = ()
    #: a task segment's Delta at its start, fixed: the Delta the previous segment ended with
    #: at their shared stop (None: free)
    delta_start: tuple | None = None
    spec: ProblemSpec = dataclasses.field(init=False, repr=False, compare=False)

    def __post_init__(self):
        """Validate every field as a problem file's (a hand-built or replaced problem too)
        and normalise it: poses and Delta become float arrays, sections pydantic models."""
        label = "Problem" if self.source == "<inline>" else f"Problem of {self.source}"
        if not isinstance(self.robot, Robot):
            raise ProblemFileError(label, "robot", "must be a Robot (see hybrid_opt.load_robot)")
        data = {key: _plain(getattr(self, key)) for key in _SPEC_FIELDS}
        data["robot"] = "<Robot>"  # the robot object was validated when it was built
        spec = _validate(ProblemSpec, data, label)
        set_ = object.__setattr__
        set_(self, "spec", spec)
        for key in ("start", "goal", "delta"):  # read-only: a problem is not changed in place
            arr = np.array(getattr(spec, key), dtype=float)
            arr.setflags(write=False)
            set_(self, key, arr)
        set_(self, "delta_bounds", (spec.delta_bounds[0], spec.delta_bounds[1]))
        for key in ("name", "samples", "margins", "detour", "timing", "objective", "optimal"):
            set_(self, key, getattr(spec, key))
        via = []
        for j, pose in enumerate(self.via):
            try:
                via.append(_pose(_plain(pose)))
            except ValueError as exc:
                raise ProblemFileError(label, f"via[{j}]", str(exc)) from None
        chain = [tuple(spec.start), *via, tuple(spec.goal)]
        for j in range(1, len(chain)):
            if chain[j] == chain[j - 1] and len(chain) > 2:
                raise ProblemFileError(label, "via", f"waypoint {j} equals the one before it")
        set_(self, "via", tuple(via))
        if self.delta_start is not None:
            try:
                ds = _scalar_or_three(_plain(self.delta_start))
            except ValueError as exc:
                raise ProblemFileError(label, "delta_start", str(exc)) from None
            lo, hi = spec.delta_bounds
            if not all(lo <= d <= hi for d in ds):
                raise ProblemFileError(label, "delta_start", f"{ds} is outside delta_bounds")
            set_(self, "delta_start", ds)

    @property
    def via_u(self) -> tuple[float, ...]:
        """The u of the pass-through waypoints (``j / m`` for m pieces), empty for a plain
        problem."""
        return tuple(float(x) for x in np.linspace(0.0, 1.0, len(self.via) + 2)[1:-1])

    @property
    def v_max(self) -> np.ndarray:
        """Speed limits in force, shape (9,), mm/s: the problem's ``timing.v_max`` or the
        robot's."""
        return self.robot.v_max if self.timing.v_max is None else np.asarray(self.timing.v_max)

    @property
    def a_max(self) -> np.ndarray:
        """Acceleration limits in force, shape (9,), mm/s^2."""
        return self.robot.a_max if self.timing.a_max is None else np.asarray(self.timing.a_max)

    @property
    def j_max(self) -> np.ndarray | None:
        """Jerk limits in force, shape (9,), mm/s^3, or None when neither the problem's
        ``timing.j_max`` nor the robot's ``actuators.j_max`` is set (no jerk stage)."""
        if self.timing.j_max is not None:
            return np.broadcast_to(np.asarray(self.timing.j_max, dtype=float), (9,)).copy()
        return self.robot.j_max

    def replace(self, **changes) -> Problem:
        """A validated copy with some fields changed, e.g. ``replace(samples=11)``.

        A section given as a mapping is merged into the current one:
        ``replace(detour={"max_offset": 0.5})`` keeps ``detour.step``.

        Raises
        ------
        ProblemFileError
            A changed value breaks the file contract, or names no field; the message names
            the field.
        """
        label = "Problem" if self.source == "<inline>" else f"Problem of {self.source}"
        known = {f.name for f in dataclasses.fields(self) if f.init}
        for key, value in list(changes.items()):
            if key not in known:
                close = difflib.get_close_matches(key, sorted(known), n=1)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                raise ProblemFileError(label, key, f"unknown field {key!r}{hint}")
            current = getattr(self, key)
            if isinstance(value, Mapping) and isinstance(current, BaseModel):
                changes[key] = {**current.model_dump(), **value}
        return dataclasses.replace(self, **changes)


_SPEC_FIELDS = (
    "name",
    "start",
    "goal",
    "samples",
    "delta_bounds",
    "delta",
    "margins",
    "detour",
    "timing",
    "objective",
    "optimal",
)
