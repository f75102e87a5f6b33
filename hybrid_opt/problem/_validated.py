"""The validated plan problem: a frozen :class:`Problem` built from a problem file.

Lengths in mm, angles in rad, times in s, masses in kg, forces in N, moments in N mm; every
field is validated as a problem file's, also when a problem is built by hand or changed with
:meth:`Problem.replace`.
"""

from __future__ import annotations

import dataclasses
import difflib
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from pydantic import BaseModel

from hybrid_opt.errors import ProblemFileError
from hybrid_opt.kinematics import Body, Load, Robot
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


def _check_stroke_margin(label: str, stroke: float, robot: Robot) -> None:
    """Refuse a stroke margin (mm) that leaves no admissible length to some leg: at or above
    half its stroke range, the band ``[leg_min + stroke, leg_max - stroke]`` is a point or
    empty (and the workspace's normalised margins lose their meaning)."""
    ranges = robot.leg_max - robot.leg_min
    k = int(np.argmin(ranges))
    half = 0.5 * float(ranges[k])
    if stroke >= half:
        raise ProblemFileError(
            label,
            "margins.stroke",
            f"{stroke:g} mm is at or above half the stroke range of leg {k + 1} ({half:g} mm): "
            "no leg length would be admissible",
        )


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
        ``det_hex_ratio``, ``det_tri_ratio`` (lower bounds of the ratios), ``stroke`` (mm) and
        ``force`` (the fraction of each ``f_max`` kept in reserve, see :attr:`force_limits`).
    detour : DetourSpec
        ``max_offset`` (mm, the paper's vartheta) and ``step`` (mm, the greedy detour's growth).
    timing : TimingSpec
        ``rate_hz`` and the problem's overrides of the actuator limits (see :attr:`v_max`).
    objective : str
    optimal : OptimalSpec
    source : str
        The file it came from (or ``"<inline>"``).
    payload : Body or None
        The payload E carries (frame ``"E"``: mass kg, com mm in E's frame from E's centre,
        inertia kg mm^2), None when the file gives none. By hand also a mapping
        ``{mass, com, inertia}`` (and ``wrench``), as the file's ``payload``.
    gravity : np.ndarray, shape (3,)
        mm/s^2, base frame; ``[0, 0, -9810]`` by default.
    wrench : np.ndarray, shape (6,)
        The file's ``payload.wrench``: ``[Fx, Fy, Fz, Mx, My, Mz]`` on the payload at the
        tool point, N and N mm, base axes; zeros by default.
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
    payload: Body | None = None
    gravity: np.ndarray = dataclasses.field(default_factory=lambda: np.array(_GRAVITY))
    wrench: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(6))
    spec: ProblemSpec = dataclasses.field(init=False, repr=False, compare=False)

    def __post_init__(self):
        """Validate every field as a problem file's (a hand-built or replaced problem too)
        and normalise it: poses and Delta become float arrays, sections pydantic models."""
        label = "Problem" if self.source == "<inline>" else f"Problem of {self.source}"
        if not isinstance(self.robot, Robot):
            raise ProblemFileError(label, "robot", "must be a Robot (see hybrid_opt.load_robot)")
        data = {key: _plain(getattr(self, key)) for key in _SPEC_FIELDS}
        data["robot"] = "<Robot>"  # the robot object was validated when it was built
        section = self._payload_section(label)
        if section is not None:
            data["payload"] = section
        spec = _validate(ProblemSpec, data, label)
        _check_stroke_margin(label, spec.margins.stroke, self.robot)
        set_ = object.__setattr__
        set_(self, "spec", spec)
        for key in ("start", "goal", "delta", "gravity"):  # read-only: not changed in place
            arr = np.array(getattr(spec, key), dtype=float)
            arr.setflags(write=False)
            set_(self, key, arr)
        wrench = np.array(spec.payload.wrench if spec.payload else (0.0,) * 6, dtype=float)
        wrench.setflags(write=False)
        set_(self, "wrench", wrench)
        has_body = self.payload is not None
        set_(self, "payload", spec.payload.body("E") if has_body else None)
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

    def _payload_section(self, label: str) -> dict | None:
        """The file's ``payload`` section of :attr:`payload` and :attr:`wrench` (None: no
        payload and no wrench), to validate as the file's."""
        payload, wrench = self.payload, _plain(self.wrench)
        if isinstance(payload, Body):
            if payload.frame != "E":
                frame = payload.frame
                raise ProblemFileError(
                    label, "payload", f"must be carried by E (frame 'E'), got frame {frame!r}"
                )
            section = {
                "mass": payload.mass,
                "com": payload.com.tolist(),
                "inertia": payload.inertia.tolist(),
            }
        elif isinstance(payload, Mapping):
            section = dict(payload)
        elif payload is None:
            if _is_zero_wrench(wrench):
                return None
            section = {"mass": 0.0}
        else:
            raise ProblemFileError(
                label,
                "payload",
                f"must be a Body, a mapping {{mass, com, inertia, wrench}} or None, got "
                f"{type(payload).__name__}",
            )
        if "wrench" in section:
            if not _is_zero_wrench(wrench):
                raise ProblemFileError(
                    label, "payload.wrench", "given twice (as payload.wrench and as wrench)"
                )
        else:
            section["wrench"] = wrench
        return section

    @cached_property
    def load(self) -> Load:
        """What the actuators carry: the robot's bodies and the payload, :attr:`gravity` and
        :attr:`wrench` (built once per problem)."""
        payload = () if self.payload is None else (self.payload,)
        return Load(self.robot.bodies + payload, self.gravity, self.wrench)

    @cached_property
    def force_limits(self) -> np.ndarray | None:
        """The force limits in force, shape (9,), N: ``(1 - margins.force) * robot.f_max``;
        None when the robot has no ``f_max`` (no force condition)."""
        if self.robot.f_max is None:
            return None
        caps = (1.0 - self.margins.force) * self.robot.f_max
        caps.setflags(write=False)
        return caps

    @property
    def joint_limits(self) -> np.ndarray | None:
        """The joints' tilt limits, shape (18,), rad (the robot's ``joint_max_angle``); None
        when the robot file sets none (no joint condition)."""
        return self.robot.joint_max_angle

    @property
    def clearance_limit(self) -> float | None:
        """The least axis distance of two legs of one mechanism, mm: ``legs.diameter +
        margins.clearance``; None when the robot file gives no diameter (no clearance
        condition)."""
        d = self.robot.leg_diameter
        return None if d is None else d + self.margins.clearance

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
        ``replace(detour={"max_offset": 0.5})`` keeps ``detour.step``. So is ``payload``, as
        the file's section: ``replace(payload={"mass": 5})`` keeps its com, inertia and the
        wrench, ``replace(payload={"wrench": [...]})`` changes :attr:`wrench`, and
        ``replace(payload=None)`` drops the payload and its wrench (unless ``wrench`` is given).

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
            elif key == "payload" and value is None:
                changes.setdefault("wrench", np.zeros(6))  # the file's section, wrench and all
            elif key == "payload" and isinstance(value, Mapping):
                value = dict(value)
                if "wrench" in value:
                    if "wrench" in changes:
                        raise ProblemFileError(
                            label, "payload.wrench", "given twice (as payload.wrench and as wrench)"
                        )
                    changes["wrench"] = value.pop("wrench")
                if isinstance(current, Body):
                    value = {
                        "mass": current.mass,
                        "com": current.com.tolist(),
                        "inertia": current.inertia.tolist(),
                        **value,
                    }
                changes[key] = value
        return dataclasses.replace(self, **changes)


_GRAVITY = (0.0, 0.0, -9810.0)


def _is_zero_wrench(value) -> bool:
    """``value`` is six zeros (no external wrench)."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        return False
    return arr.shape == (6,) and not np.any(arr)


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
    "gravity",
)
