"""Robot and problem files (MODEL.md, "Files and commands"): strict validation and loading.

Files are read with :func:`hybrid_opt.problem.load_yaml_file` (at most 10 MB, UTF-8, YAML
1.2 numbers; anchors, aliases, duplicate keys, deep nesting and Python tags refused) and
validated with pydantic v2. Every bound sits on its pydantic field, so pydantic itself names
the field of an error; any error becomes a :class:`~hybrid_opt.errors.ProblemFileError`
whose one-line message names the file and the dotted field, e.g.
``problems/x.yaml: margins.det_hex_ratio: must be a finite number``. A mistyped key is named
with the closest valid key (``did you mean 'home_height'?``).

Limits that keep a valid-looking file from running for hours or out of memory are part of
the contract (:data:`LIMITS`): samples, the greedy detour's grid, the control rate, the size
of poses and of the name.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import os
import typing
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Discriminator,
    Field,
    Tag,
    ValidationError,
    ValidationInfo,
    field_validator,
)

from hybrid_opt.errors import ProblemFileError
from hybrid_opt.kinematics import Geometry, Robot
from hybrid_opt.problem._yaml import load_yaml_file

__all__ = [
    "LIMITS",
    "DetourSpec",
    "MarginsSpec",
    "OptimalSpec",
    "Problem",
    "ProblemSpec",
    "RobotSpec",
    "TimingSpec",
    "load_problem",
    "load_robot",
    "problem_from_dict",
    "robot_from_dict",
]

#: what a problem file may ask for on this machine (README, "Limits")
LIMITS = {
    "samples": 2001,  # ~6 s per planner at 2001 (the paper uses 101)
    "detour_sizes": 1000,  # detour.max_offset / detour.step: 6 via points per size and sample
    "greedy_trials": 200_000,  # samples x detour sizes (greedy_fails: 2001 x 1000 took 110 s)
    "max_offset_mm": 1000.0,
    "rate_hz": 10_000.0,
    "position_mm": 10_000.0,  # |x|, |y|, |z| of a pose
    "angle_rad": 2 * math.pi,  # |alpha|, |beta|, |gamma| of a pose
    "name_chars": 200,
}

# --- field types ------------------------------------------------------------------------------


def _finite(v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise ValueError(f"must be a number, got {v!r}")
    if not math.isfinite(v):
        raise ValueError(f"must be a finite number, got {v!r}")
    return float(v)


def _vector(n: int):
    def check(v: Any) -> tuple[float, ...]:
        if not isinstance(v, list | tuple):
            raise ValueError(f"must be a list of {n} numbers, got {v!r}")
        if len(v) != n:
            raise ValueError(f"must have {n} values, got {len(v)}")
        return tuple(_finite(x) for x in v)

    return check


def _one_or_nine(v: Any) -> tuple[float, ...]:
    if isinstance(v, list | tuple):
        return _vector(9)(v)
    return (_finite(v),) * 9


def _scalar_or_three(v: Any) -> tuple[float, ...]:
    if isinstance(v, list | tuple):
        return _vector(3)(v)
    return (_finite(v),) * 3


def _robot_ref(v: Any) -> str | dict:
    if isinstance(v, dict):
        return v
    if isinstance(v, str):
        if not v or len(v) > 4096 or not v.isprintable():
            raise ValueError("must be a robot file path (1-4096 characters, no control characters)")
        return v
    raise ValueError(f"must be a robot file path or a robot mapping, got {_short(v)}")


def _short(v: Any, limit: int = 60) -> str:
    text = repr(v)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _name(v: Any) -> str:
    if not isinstance(v, str):
        raise ValueError(f"must be a string, got {_short(v)}")
    if not v.strip():
        raise ValueError("must not be empty")
    if len(v) > LIMITS["name_chars"]:
        raise ValueError(f"must have at most {LIMITS['name_chars']} characters, got {len(v)}")
    if not v.isprintable():
        raise ValueError("must not contain control characters (newline, NUL, ...)")
    return v


def _pose(v: Any) -> tuple[float, ...]:
    pose = _vector(6)(v)
    lim_p, lim_a = LIMITS["position_mm"], LIMITS["angle_rad"]
    if max(abs(x) for x in pose[:3]) > lim_p or max(abs(a) for a in pose[3:]) > lim_a:
        raise ValueError(
            f"must be within +-{lim_p:g} mm and +-{lim_a:.4g} rad (mm and rad: check the "
            f"units), got {list(pose)}"
        )
    return pose


def _above(limit: float, unit: str = "", strict: bool = True):
    """An after-validator: every value (a number or a tuple of them) above ``limit``."""
    sign = ">" if strict else ">="

    def check(v):
        worst = min(v) if isinstance(v, tuple) else v
        if worst < limit or (strict and worst == limit):
            raise ValueError(f"must be {sign} {limit:g}{unit}, got {worst:g}")
        return v

    return AfterValidator(check)


def _count(n: int, what: str):
    def check(v):
        if len(v) != n:
            raise ValueError(f"must have {n} {what}, got {len(v)}")
        return v

    return AfterValidator(check)


Finite = Annotated[float, BeforeValidator(_finite)]
Positive = Annotated[float, BeforeValidator(_finite), _above(0.0)]
PositiveMM = Annotated[float, BeforeValidator(_finite), _above(0.0, " mm")]
NonNegative = Annotated[float, BeforeValidator(_finite), _above(0.0, strict=False)]
NonNegativeMM = Annotated[float, BeforeValidator(_finite), _above(0.0, " mm", strict=False)]
Vec3 = Annotated[tuple[float, ...], BeforeValidator(_vector(3))]
Pose = Annotated[tuple[float, ...], BeforeValidator(_pose)]
Name = Annotated[str, BeforeValidator(_name)]
Nine = Annotated[tuple[float, ...], BeforeValidator(_one_or_nine)]
PositiveNine = Annotated[tuple[float, ...], BeforeValidator(_one_or_nine), _above(0.0)]
Three = Annotated[tuple[float, ...], BeforeValidator(_scalar_or_three)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True, allow_inf_nan=False)


class Ring(_Strict):
    """Joints on a circle about the frame's z axis, z = 0 (radius mm, angles in degrees)."""

    radius: PositiveMM
    angles_deg: list[Finite]

    def positions(self) -> np.ndarray:
        """The joint positions, shape (M, 3), mm."""
        ang = np.deg2rad(np.asarray(self.angles_deg, dtype=float))
        return np.column_stack(
            [self.radius * np.cos(ang), self.radius * np.sin(ang), np.zeros_like(ang)]
        )


class Ring6(Ring):
    angles_deg: Annotated[list[Finite], _count(6, "angles")]


class Ring3(Ring):
    angles_deg: Annotated[list[Finite], _count(3, "angles")]


def _joint_form(v: Any) -> str | None:
    return "ring" if isinstance(v, dict) else "rows" if isinstance(v, list | tuple) else None


def _joint_set(ring: type[Ring], n: int):
    """A joint set: a ring ``{radius, angles_deg}`` or ``n`` explicit rows ``[x, y, z]``."""
    rows = Annotated[list[Vec3], _count(n, "rows [x, y, z]")]
    return Annotated[
        Annotated[ring, Tag("ring")] | Annotated[rows, Tag("rows")],
        Discriminator(
            _joint_form,
            custom_error_type="joint_set",
            custom_error_message=f"must be a ring {{radius, angles_deg}} or {n} rows [x, y, z]",
        ),
    ]


def _positions(joints: Ring | list) -> np.ndarray:
    return joints.positions() if isinstance(joints, Ring) else np.asarray(joints, dtype=float)


Joints6 = _joint_set(Ring6, 6)
Joints3 = _joint_set(Ring3, 3)


class HexapodSpec(_Strict):
    base_joints: Joints6
    platform_joints: Joints6
    home_height: PositiveMM


class TripodSpec(_Strict):
    lower_joints: Joints3
    upper_joints: Joints3
    home_height: PositiveMM


class LegsSpec(_Strict):
    """Stroke limits of legs 1..9, mm (one number or nine)."""

    min: Annotated[tuple[float, ...], BeforeValidator(_one_or_nine), _above(0.0, " mm")]
    max: Nine

    @field_validator("max")
    @classmethod
    def _ordered(cls, v, info: ValidationInfo):
        lo = info.data.get("min")
        for k, hi in enumerate(v):
            if lo is not None and lo[k] >= hi:
                raise ValueError(f"min >= max for leg {k + 1} ({lo[k]} >= {hi} mm)")
        return v


class ActuatorSpec(_Strict):
    v_max: PositiveNine = Field(description="mm/s")
    a_max: PositiveNine = Field(description="mm/s^2")
    j_max: PositiveNine | None = Field(None, description="mm/s^3, optional (issue 11)")


class RobotSpec(_Strict):
    name: Name = "robot"
    hexapod: HexapodSpec
    tripod: TripodSpec
    tool_offset: Vec3 = (0.0, 0.0, 0.0)
    legs: LegsSpec
    actuators: ActuatorSpec

    def build(self) -> Robot:
        geo = Geometry(
            base_joints=_positions(self.hexapod.base_joints),
            platform_joints=_positions(self.hexapod.platform_joints),
            h_hex=self.hexapod.home_height,
            lower_joints=_positions(self.tripod.lower_joints),
            upper_joints=_positions(self.tripod.upper_joints),
            h_tri=self.tripod.home_height,
            tool_offset=np.asarray(self.tool_offset, dtype=float),
        )
        return Robot(
            name=self.name,
            geometry=geo,
            leg_min=np.asarray(self.legs.min),
            leg_max=np.asarray(self.legs.max),
            v_max=np.asarray(self.actuators.v_max),
            a_max=np.asarray(self.actuators.a_max),
            j_max=None if self.actuators.j_max is None else np.asarray(self.actuators.j_max),
        )


class MarginsSpec(_Strict):
    """Margins of the singularity-free condition: both ratios' lower bounds and the distance
    of every leg from its stroke limits (mm)."""

    det_hex_ratio: NonNegative = 0.1
    det_tri_ratio: NonNegative = 0.1
    stroke: NonNegativeMM = Field(0.0, description="mm")


class DetourSpec(_Strict):
    max_offset: Annotated[
        float, BeforeValidator(_finite), _above(0.0, " mm", strict=False), Field(le=1000.0)
    ] = Field(20.0, description="mm, the paper's vartheta")
    step: PositiveMM = Field(1.0, description="mm, growth of the greedy detour per trial")

    @field_validator("step")
    @classmethod
    def _grid(cls, v, info: ValidationInfo):
        offset = info.data.get("max_offset")
        if offset is not None and offset / v > LIMITS["detour_sizes"]:
            raise ValueError(
                f"max_offset / step = {offset / v:.3g} detour sizes (6 via points each, at every "
                f"sample) is over the limit of {LIMITS['detour_sizes']}: take a larger step"
            )
        return v


class TimingSpec(_Strict):
    """Control rate (Hz) and the actuator limits overriding the robot's (mm/s, mm/s^2)."""

    rate_hz: Annotated[float, BeforeValidator(_finite), _above(0.0), Field(le=10_000.0)] = 100.0
    v_max: PositiveNine | None = None
    a_max: PositiveNine | None = None
    j_max: PositiveNine | None = Field(None, description="mm/s^3, the jerk limit (issue 11)")


def _auto_or_bool(v: Any):
    if v is True or v is False or v == "auto":
        return v
    raise ValueError(f"must be true, false or auto, got {_short(v)}")


class OptimalSpec(_Strict):
    """Options of the optimal planner (not in MODEL.md; see the README)."""

    delta_per_freedom: Annotated[bool | Literal["auto"], BeforeValidator(_auto_or_bool)] = "auto"
    delta_control_points: int = Field(8, ge=4, le=40)
    offset_control_points: int = Field(10, ge=9, le=40)
    seed: Literal["nominal", "greedy"] = "nominal"
    max_rounds: int = Field(4, ge=1, le=20)
    max_iter: int = Field(300, ge=1, le=1000)


def _ordered_pair(v: tuple[float, ...]) -> tuple[float, ...]:
    if v[0] >= v[1]:
        raise ValueError(f"min >= max ({v[0]} >= {v[1]})")
    if v[0] < 0.0 or v[1] > 1.0:
        raise ValueError(f"must lie within [0, 1] (the split factor's range), got {list(v)}")
    return v


class ProblemSpec(_Strict):
    name: Name | None = None
    robot: Annotated[Any, BeforeValidator(_robot_ref)]
    start: Pose
    goal: Pose
    samples: int = Field(101, ge=3, le=2001)
    # delta_bounds comes before delta: delta's validator reads it
    delta_bounds: Annotated[
        tuple[float, ...], BeforeValidator(_vector(2)), AfterValidator(_ordered_pair)
    ] = (0.0, 1.0)
    delta: Three = (0.5, 0.5, 0.5)
    margins: MarginsSpec = MarginsSpec()
    detour: DetourSpec = DetourSpec()
    timing: TimingSpec = TimingSpec()
    objective: Literal["smooth", "margin", "fast"] = "smooth"
    optimal: OptimalSpec = OptimalSpec()

    @field_validator("detour")
    @classmethod
    def _greedy_work(cls, v, info: ValidationInfo):
        samples = info.data.get("samples")
        trials = (samples or 0) * v.max_offset / v.step
        if trials > LIMITS["greedy_trials"]:
            raise ValueError(
                f"samples x max_offset / step = {trials:,.0f} greedy detour trials (x 6 "
                f"directions) is over the limit of {LIMITS['greedy_trials']:,}: take a larger "
                "step (or fewer samples)"
            )
        return v

    @field_validator("delta")
    @classmethod
    def _within_bounds(cls, v, info: ValidationInfo):
        bounds = info.data.get("delta_bounds")
        if bounds is not None:
            for d in v:
                if not bounds[0] <= d <= bounds[1]:
                    raise ValueError(f"{d} is outside delta_bounds [{bounds[0]}, {bounds[1]}]")
        return v


# --- the loaded forms -------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Problem:
    """A plan problem, validated (MODEL.md's problem file), its sections kept as they are.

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


def _plain(value):
    """A field's value as a file would hold it (for validation)."""
    if isinstance(value, BaseModel):
        return value.model_dump()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


def _format_loc(loc: tuple) -> str:
    """``("waypoints", 3, "pose")`` -> ``waypoints[3].pose`` (union tags left out)."""
    out = ""
    for p in loc:
        if p in ("ring", "rows"):
            continue
        if isinstance(p, int):
            out += f"[{p}]"
            continue
        text = str(p)
        if not text.isprintable() or len(text) > 80:  # a newline must not split the line
            text = repr(text[:80])
        out += f".{text}" if out else text
    return out


def _model_at(root: type[BaseModel], loc: tuple) -> type[BaseModel] | None:
    """The model class whose fields hold the last part of ``loc`` (for key suggestions)."""
    model: type[BaseModel] | None = root
    for part in loc[:-1]:
        if part in ("ring", "rows") or model is None:
            continue
        field = model.model_fields.get(str(part))
        model = None if field is None else _find_model(field.annotation)
    return model


def _find_model(tp) -> type[BaseModel] | None:
    if isinstance(tp, type) and issubclass(tp, BaseModel):
        return tp
    for arg in typing.get_args(tp):
        found = _find_model(arg)
        if found is not None:
            return found
    return None


def _message(root: type[BaseModel], err: dict) -> str:
    kind = err["type"]
    if kind == "missing":
        return "required field is missing"
    if kind == "extra_forbidden":
        model = _model_at(root, err["loc"])
        key = str(err["loc"][-1])
        close = difflib.get_close_matches(key, list(model.model_fields) if model else [], n=1)
        return f"unknown field {key!r}" + (f" (did you mean {close[0]!r}?)" if close else "")
    if kind in ("model_type", "dict_type"):
        return f"must be a mapping of fields, got {err.get('input')!r}"
    msg = err["msg"]
    return msg[len("Value error, ") :] if msg.startswith("Value error, ") else msg


def _validate(model: type[BaseModel], data, source: str, prefix: str = ""):
    """Validate ``data`` with a pydantic model; the first error (a mistyped key before the
    field it leaves missing) becomes a ProblemFileError naming the dotted field."""
    try:
        return model.model_validate(data)
    except ValidationError as err:
        errors = err.errors()
        first = next((e for e in errors if e["type"] == "extra_forbidden"), errors[0])
        loc = _format_loc(first["loc"])
        field = f"{prefix}{loc}" if loc else prefix.rstrip(".")
        raise ProblemFileError(source, field, _message(model, first)) from None


def _read_yaml(path: Path) -> dict:
    return load_yaml_file(path)


def robot_from_dict(data: dict, source: str = "<inline>", prefix: str = "") -> Robot:
    """Validate a robot mapping (MODEL.md's robot file) and build the :class:`Robot`."""
    spec = _validate(RobotSpec, data, source, prefix)
    with np.errstate(all="ignore"):
        robot = spec.build()
    for part, det in (("hexapod", robot.det_hex_home), ("tripod", robot.det_tri_home)):
        if not np.isfinite(det) or abs(det) < 1e-9:
            raise ProblemFileError(
                source,
                f"{prefix}{part}",
                f"the {part} is singular at home (det = {det:.3g}): check its joint layout",
            )
    return robot


def load_robot(path: str | Path) -> Robot:
    """Load and validate a robot YAML file.

    Raises
    ------
    ProblemFileError
        The file is missing, not YAML, or breaks MODEL.md; the message names file and field.
    """
    path = Path(path)
    return robot_from_dict(_read_yaml(path), str(path))


def _problem(spec: ProblemSpec, robot: Robot, source: str) -> Problem:
    name = spec.name or (Path(source).stem if source != "<inline>" else "problem")
    return Problem(
        name=name or "problem",
        robot=robot,
        start=np.asarray(spec.start),
        goal=np.asarray(spec.goal),
        samples=spec.samples,
        delta=np.asarray(spec.delta),
        delta_bounds=(spec.delta_bounds[0], spec.delta_bounds[1]),
        margins=spec.margins,
        detour=spec.detour,
        timing=spec.timing,
        objective=spec.objective,
        optimal=spec.optimal,
        source=source,
    )


def problem_from_dict(
    data: dict, source: str = "<inline>", base_dir: Path | None = None
) -> Problem:
    """Validate a problem mapping and build the :class:`Problem`."""
    if isinstance(data, dict) and "hexapod" in data and "robot" not in data:
        raise ProblemFileError(
            source, "", "this is a robot file, not a problem file (a problem names it: robot:)"
        )
    spec = _validate(ProblemSpec, data, source)
    if isinstance(spec.robot, str):
        robot_path = Path(spec.robot)
        if not robot_path.is_absolute():
            robot_path = (base_dir or Path.cwd()) / robot_path
        if not os.path.lexists(robot_path):
            raise ProblemFileError(
                source, "robot", f"robot file {spec.robot!r} not found (looked for {robot_path})"
            )
        robot = load_robot(robot_path)  # a folder, FIFO or link loop is named as such
    else:
        robot = robot_from_dict(spec.robot, source, prefix="robot.")
    return _problem(spec, robot, source)


def load_problem(path: str | Path) -> Problem:
    """Load and validate a problem YAML file; ``robot`` is resolved relative to it.

    Raises
    ------
    ProblemFileError
        Bad input; the one-line message names the file and the field.
    """
    path = Path(path)
    # the robot is found beside the problem file itself, not beside a symbolic link to it
    return problem_from_dict(_read_yaml(path), str(path), base_dir=path.resolve().parent)
