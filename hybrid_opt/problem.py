"""Robot and problem files (MODEL.md, "Files and commands"): strict validation and loading.

Files are read with ``yaml.safe_load`` and validated with pydantic v2. Any error becomes a
:class:`~hybrid_opt.errors.ProblemFileError` whose one-line message names the file and the
dotted field, e.g. ``problems/x.yaml: margins.det_hex_ratio: must be a finite number``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import yaml
from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    ValidationError,
    model_validator,
)

from hybrid_opt.errors import ProblemFileError
from hybrid_opt.kinematics.model import Geometry
from hybrid_opt.robot import Robot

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
    if isinstance(v, str | dict):
        return v
    raise ValueError(f"must be a robot file path or a robot mapping, got {v!r}")


Finite = Annotated[float, BeforeValidator(_finite)]
Vec3 = Annotated[tuple[float, ...], BeforeValidator(_vector(3))]
Vec6 = Annotated[tuple[float, ...], BeforeValidator(_vector(6))]
Nine = Annotated[tuple[float, ...], BeforeValidator(_one_or_nine)]
Three = Annotated[tuple[float, ...], BeforeValidator(_scalar_or_three)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True, allow_inf_nan=False)


class Ring(_Strict):
    """Joints on a circle about the frame's z axis, z = 0."""

    radius: Finite
    angles_deg: list[Finite]

    @model_validator(mode="after")
    def _positive(self):
        if self.radius <= 0:
            raise ValueError(f"radius: must be > 0 mm, got {self.radius}")
        return self

    def rows(self) -> np.ndarray:
        ang = np.deg2rad(np.asarray(self.angles_deg, dtype=float))
        return np.column_stack(
            [self.radius * np.cos(ang), self.radius * np.sin(ang), np.zeros_like(ang)]
        )


def _joint_set(n: int):
    def check(v: Any) -> np.ndarray:
        if isinstance(v, dict):
            ring = Ring.model_validate(v)
            if len(ring.angles_deg) != n:
                raise ValueError(f"angles_deg: must have {n} angles, got {len(ring.angles_deg)}")
            return ring.rows()
        if isinstance(v, list | tuple):
            if len(v) != n:
                raise ValueError(f"must have {n} rows [x, y, z], got {len(v)}")
            return np.array([_vector(3)(row) for row in v])
        raise ValueError(f"must be a ring {{radius, angles_deg}} or {n} rows [x, y, z]")

    return Annotated[Any, BeforeValidator(check)]


Joints6 = _joint_set(6)
Joints3 = _joint_set(3)


class HexapodSpec(_Strict):
    base_joints: Joints6
    platform_joints: Joints6
    home_height: Finite


class TripodSpec(_Strict):
    lower_joints: Joints3
    upper_joints: Joints3
    home_height: Finite


class LegsSpec(_Strict):
    min: Nine
    max: Nine

    @model_validator(mode="after")
    def _ordered(self):
        for k, (lo, hi) in enumerate(zip(self.min, self.max, strict=True)):
            if lo >= hi:
                raise ValueError(f"min >= max for leg {k + 1} ({lo} >= {hi} mm)")
            if lo <= 0:
                raise ValueError(f"min: must be > 0 mm, got {lo} for leg {k + 1}")
        return self


def _positive_nine(name: str, vals: tuple[float, ...] | None) -> None:
    if vals is not None and min(vals) <= 0:
        raise ValueError(f"{name}: must be > 0, got {min(vals)}")


class ActuatorSpec(_Strict):
    v_max: Nine = Field(description="mm/s")
    a_max: Nine = Field(description="mm/s^2")

    @model_validator(mode="after")
    def _positive(self):
        _positive_nine("v_max", self.v_max)
        _positive_nine("a_max", self.a_max)
        return self


class RobotSpec(_Strict):
    name: str = "robot"
    hexapod: HexapodSpec
    tripod: TripodSpec
    tool_offset: Vec3 = (0.0, 0.0, 0.0)
    legs: LegsSpec
    actuators: ActuatorSpec

    @model_validator(mode="after")
    def _heights(self):
        if self.hexapod.home_height <= 0:
            raise ValueError(f"hexapod.home_height: must be > 0 mm, got {self.hexapod.home_height}")
        if self.tripod.home_height <= 0:
            raise ValueError(f"tripod.home_height: must be > 0 mm, got {self.tripod.home_height}")
        return self

    def build(self) -> Robot:
        geo = Geometry(
            base_joints=self.hexapod.base_joints,
            platform_joints=self.hexapod.platform_joints,
            h_hex=self.hexapod.home_height,
            lower_joints=self.tripod.lower_joints,
            upper_joints=self.tripod.upper_joints,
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
        )


class MarginsSpec(_Strict):
    det_hex_ratio: Finite = 0.1
    det_tri_ratio: Finite = 0.1
    stroke: Finite = Field(0.0, description="mm")

    @model_validator(mode="after")
    def _non_negative(self):
        for key in ("det_hex_ratio", "det_tri_ratio", "stroke"):
            if getattr(self, key) < 0:
                raise ValueError(f"{key}: must be >= 0, got {getattr(self, key)}")
        return self


class DetourSpec(_Strict):
    max_offset: Finite = Field(20.0, description="mm, the paper's vartheta")
    step: Finite = Field(1.0, description="mm, growth of the greedy detour per trial")

    @model_validator(mode="after")
    def _positive(self):
        if self.max_offset < 0:
            raise ValueError(f"max_offset: must be >= 0 mm, got {self.max_offset}")
        if self.step <= 0:
            raise ValueError(f"step: must be > 0 mm, got {self.step}")
        return self


class TimingSpec(_Strict):
    rate_hz: Finite = 100.0
    v_max: Nine | None = None
    a_max: Nine | None = None

    @model_validator(mode="after")
    def _positive(self):
        if self.rate_hz <= 0:
            raise ValueError(f"rate_hz: must be > 0, got {self.rate_hz}")
        _positive_nine("v_max", self.v_max)
        _positive_nine("a_max", self.a_max)
        return self


class OptimalSpec(_Strict):
    """Options of the optimal planner (not in MODEL.md; see the README)."""

    delta_per_freedom: bool = False
    delta_control_points: int = Field(8, ge=4, le=40)
    offset_control_points: int = Field(10, ge=9, le=40)
    seed: Literal["nominal", "greedy"] = "nominal"
    max_rounds: int = Field(4, ge=1, le=20)
    max_iter: int = Field(300, ge=1)


class ProblemSpec(_Strict):
    name: str | None = None
    robot: Annotated[Any, BeforeValidator(_robot_ref)]
    start: Vec6
    goal: Vec6
    samples: int = Field(101, ge=3, le=100_000)
    delta: Three = (0.5, 0.5, 0.5)
    delta_bounds: Annotated[tuple[float, ...], BeforeValidator(_vector(2))] = (0.0, 1.0)
    margins: MarginsSpec = MarginsSpec()
    detour: DetourSpec = DetourSpec()
    timing: TimingSpec = TimingSpec()
    objective: Literal["smooth", "margin", "fast"] = "smooth"
    optimal: OptimalSpec = OptimalSpec()

    @model_validator(mode="after")
    def _delta(self):
        lo, hi = self.delta_bounds
        if lo >= hi:
            raise ValueError(f"delta_bounds: min >= max ({lo} >= {hi})")
        for d in self.delta:
            if not lo <= d <= hi:
                raise ValueError(f"delta: {d} is outside delta_bounds [{lo}, {hi}]")
        return self


# --- the loaded forms -------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Problem:
    """A plan problem, validated (MODEL.md's problem file).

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
    margin_hex, margin_tri : float
        Lower bounds on ``det_hex_ratio`` and ``det_tri_ratio``.
    margin_stroke : float
        Required distance of every leg from its stroke limits, mm.
    max_offset : float
        Largest detour from the nominal position, mm (the paper's vartheta).
    detour_step : float
        Growth of the greedy detour per trial, mm.
    rate_hz : float
        Control rate of written profiles, Hz.
    v_max, a_max : np.ndarray, shape (9,)
        Actuator limits in force (robot's, or the problem's ``timing`` override), mm/s, mm/s^2.
    objective : str
    optimal : OptimalSpec
    source : str
        The file it came from (or ``"<inline>"``).
    """

    name: str
    robot: Robot
    start: np.ndarray
    goal: np.ndarray
    samples: int
    delta: np.ndarray
    delta_bounds: tuple[float, float]
    margin_hex: float
    margin_tri: float
    margin_stroke: float
    max_offset: float
    detour_step: float
    rate_hz: float
    v_max: np.ndarray
    a_max: np.ndarray
    objective: str
    optimal: OptimalSpec
    source: str = "<inline>"

    def replace(self, **changes) -> Problem:
        """A copy with some fields changed (e.g. ``samples``)."""
        return dataclasses.replace(self, **changes)


def _format_loc(loc: tuple) -> str:
    return ".".join(str(p) for p in loc if not (isinstance(p, str) and p.startswith("function-")))


def _raise_from_validation(path: str, err: ValidationError, prefix: str = "") -> None:
    first = err.errors()[0]
    loc = _format_loc(first["loc"])
    msg = first["msg"]
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, ") :]
    # a model-level message "field: problem" refines the location
    if ": " in msg and first["type"] == "value_error":
        head, rest = msg.split(": ", 1)
        if head.replace("_", "").isalnum() and " " not in head:
            loc = f"{loc}.{head}" if loc else head
            msg = rest
    if first["type"] == "missing":
        msg = "required field is missing"
    elif first["type"] == "extra_forbidden":
        msg = "unknown field"
    elif first["type"] in ("model_type", "dict_type"):
        msg = f"must be a mapping of fields, got {first.get('input')!r}"
    field = f"{prefix}{loc}" if loc else prefix.rstrip(".")
    raise ProblemFileError(path, field, msg) from None


def _read_yaml(path: Path) -> dict:
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ProblemFileError(str(path), "", f"cannot read file: {exc.strerror}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise ProblemFileError(str(path), "", f"not valid YAML{where}") from None
    if not isinstance(data, dict):
        raise ProblemFileError(str(path), "", "must be a YAML mapping of fields")
    return data


def robot_from_dict(data: dict, source: str = "<inline>", prefix: str = "") -> Robot:
    """Validate a robot mapping (MODEL.md's robot file) and build the :class:`Robot`."""
    try:
        spec = RobotSpec.model_validate(data)
    except ValidationError as err:
        _raise_from_validation(source, err, prefix)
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


def problem_from_dict(
    data: dict, source: str = "<inline>", base_dir: Path | None = None
) -> Problem:
    """Validate a problem mapping and build the :class:`Problem`."""
    try:
        spec = ProblemSpec.model_validate(data)
    except ValidationError as err:
        _raise_from_validation(source, err)
    if isinstance(spec.robot, str):
        robot_path = Path(spec.robot)
        if not robot_path.is_absolute():
            robot_path = (base_dir or Path.cwd()) / robot_path
        if not robot_path.is_file():
            raise ProblemFileError(
                source, "robot", f"robot file {spec.robot!r} not found (looked for {robot_path})"
            )
        robot = load_robot(robot_path)
    else:
        robot = robot_from_dict(spec.robot, source, prefix="robot.")
    v_max = np.asarray(spec.timing.v_max) if spec.timing.v_max is not None else robot.v_max
    a_max = np.asarray(spec.timing.a_max) if spec.timing.a_max is not None else robot.a_max
    name = spec.name or (Path(source).stem if source != "<inline>" else "problem")
    return Problem(
        name=name,
        robot=robot,
        start=np.asarray(spec.start),
        goal=np.asarray(spec.goal),
        samples=spec.samples,
        delta=np.asarray(spec.delta),
        delta_bounds=(spec.delta_bounds[0], spec.delta_bounds[1]),
        margin_hex=spec.margins.det_hex_ratio,
        margin_tri=spec.margins.det_tri_ratio,
        margin_stroke=spec.margins.stroke,
        max_offset=spec.detour.max_offset,
        detour_step=spec.detour.step,
        rate_hz=spec.timing.rate_hz,
        v_max=v_max,
        a_max=a_max,
        objective=spec.objective,
        optimal=spec.optimal,
        source=source,
    )


def load_problem(path: str | Path) -> Problem:
    """Load and validate a problem YAML file; ``robot`` is resolved relative to it.

    Raises
    ------
    ProblemFileError
        Bad input; the one-line message names the file and the field.
    """
    path = Path(path)
    return problem_from_dict(_read_yaml(path), str(path), base_dir=path.parent)
