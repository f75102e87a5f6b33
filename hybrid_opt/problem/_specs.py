"""The strict pydantic specs of robot and problem files (docs/model.md, "Robot file (YAML)"
and "Problem file (YAML)").

Every spec forbids unknown keys, coerces nothing (``strict``) and is frozen; every bound sits
on its field, so pydantic itself names the field of an error. Lengths in mm, angles in rad (a
ring's ``angles_deg`` in degrees), actuator limits in mm/s, mm/s^2, mm/s^3 and N, rates in Hz;
masses in kg, inertia in kg mm^2, gravity in mm/s^2, a wrench in N and N mm.
"""

from __future__ import annotations

import importlib.util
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
    ValidationInfo,
    field_validator,
    model_validator,
)

from hybrid_opt.kinematics import Body, Geometry, Robot, check_inertia
from hybrid_opt.problem._fields import (
    LIMITS,
    Finite,
    Fraction,
    Inertia,
    Name,
    Nine,
    NonNegative,
    NonNegativeMM,
    Pose,
    PositiveMM,
    PositiveNine,
    Six,
    Three,
    Vec3,
    _above,
    _auto_or_bool,
    _count,
    _finite,
    _one_or_nine,
    _ordered_pair,
    _robot_ref,
    _vector,
)

__all__ = [
    "ActuatorSpec",
    "BodiesSpec",
    "BodySpec",
    "DetourSpec",
    "HexapodSpec",
    "LegsSpec",
    "MarginsSpec",
    "OptimalSpec",
    "PayloadSpec",
    "ProblemSpec",
    "Ring",
    "Ring3",
    "Ring6",
    "RobotSpec",
    "TimingSpec",
    "TripodSpec",
]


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
    """Stroke limits of legs 1..9, mm (one number or nine), and the legs' diameter (mm; each
    leg a cylinder about its axis, for the clearance condition)."""

    min: Annotated[tuple[float, ...], BeforeValidator(_one_or_nine), _above(0.0, " mm")]
    max: Nine
    diameter: PositiveMM | None = Field(None, description="mm, optional")

    @field_validator("max")
    @classmethod
    def _ordered(cls, v, info: ValidationInfo):
        lo = info.data.get("min")
        for k, hi in enumerate(v):
            if lo is not None and lo[k] >= hi:
                raise ValueError(f"min >= max for leg {k + 1} ({lo[k]} >= {hi} mm)")
        return v


#: a joint's tilt limit, deg: above 0, at most 90 (a joint tilting further is not a joint)
JointAngle = Annotated[float, BeforeValidator(_finite), _above(0.0, " deg"), Field(le=90.0)]


class JointsSpec(_Strict):
    """Tilt limits of the joints from their home direction, deg: one value for all, or one
    per joint set (a set's own value wins; a set with neither is not limited)."""

    max_angle_deg: JointAngle | None = None
    hexapod_base: JointAngle | None = None
    hexapod_platform: JointAngle | None = None
    tripod_lower: JointAngle | None = None
    tripod_upper: JointAngle | None = None

    @model_validator(mode="after")
    def _some(self):
        if all(getattr(self, k) is None for k in (*_JOINT_SETS, "max_angle_deg")):
            raise ValueError("give max_angle_deg or a limit per joint set")
        return self

    def limits(self) -> np.ndarray:
        """The 18 limits, rad, in the order of :data:`~hybrid_opt.kinematics.JOINT_NAMES`
        (pi for a set without a limit: every angle is within it)."""
        sizes = (6, 6, 3, 3)
        out = []
        for name, n in zip(_JOINT_SETS, sizes, strict=True):
            deg = getattr(self, name)
            deg = self.max_angle_deg if deg is None else deg
            out += [np.pi if deg is None else np.deg2rad(deg)] * n
        return np.asarray(out)


_JOINT_SETS = ("hexapod_base", "hexapod_platform", "tripod_lower", "tripod_upper")


class ActuatorSpec(_Strict):
    v_max: PositiveNine = Field(description="mm/s")
    a_max: PositiveNine = Field(description="mm/s^2")
    j_max: PositiveNine | None = Field(None, description="mm/s^3, optional")
    f_max: PositiveNine | None = Field(None, description="N, axial force, optional")


_ZERO_INERTIA = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


class BodySpec(_Strict):
    """A rigid body: mass (kg), centre of mass in the body's frame from its centre (mm) and
    inertia about the centre of mass in body axes (kg mm^2: three principal moments or a
    symmetric 3x3 matrix; positive definite for a body with a mass, or all zeros, a point
    mass, the default)."""

    mass: NonNegative = Field(description="kg")
    com: Vec3 = Field((0.0, 0.0, 0.0), description="mm, body frame")
    inertia: Inertia = Field(_ZERO_INERTIA, description="kg mm^2, about the com, body axes")

    @field_validator("inertia")
    @classmethod
    def _physical(cls, v, info: ValidationInfo):
        mass = info.data.get("mass")
        check_inertia(0.0 if mass is None else mass, v)
        return v

    def body(self, frame: str) -> Body:
        """The :class:`~hybrid_opt.kinematics.Body` of frame ``"A"`` or ``"E"``."""
        return Body(frame, self.mass, np.asarray(self.com), np.asarray(self.inertia))


class BodiesSpec(_Strict):
    """The robot's own rigid bodies: platform A with the tripod's fixed parts, platform E."""

    platform_a: BodySpec | None = None
    platform_e: BodySpec | None = None

    def bodies(self) -> tuple[Body, ...]:
        out = []
        for frame, spec in (("A", self.platform_a), ("E", self.platform_e)):
            if spec is not None:
                out.append(spec.body(frame))
        return tuple(out)


class PayloadSpec(BodySpec):
    """The payload E carries (a body, com in E's frame from E's centre) and a constant
    external wrench on it at the tool point, ``[Fx, Fy, Fz, Mx, My, Mz]`` in N and N mm,
    base axes (a process force)."""

    wrench: Six = Field((0.0,) * 6, description="N and N mm, base axes, at the tool point")


class RobotSpec(_Strict):
    name: Name = "robot"
    hexapod: HexapodSpec
    tripod: TripodSpec
    tool_offset: Vec3 = (0.0, 0.0, 0.0)
    legs: LegsSpec
    actuators: ActuatorSpec
    bodies: BodiesSpec | None = None
    joints: JointsSpec | None = None

    def geometry(self) -> Geometry:
        """The joint positions and heights, mm."""
        return Geometry(
            base_joints=_positions(self.hexapod.base_joints),
            platform_joints=_positions(self.hexapod.platform_joints),
            h_hex=self.hexapod.home_height,
            lower_joints=_positions(self.tripod.lower_joints),
            upper_joints=_positions(self.tripod.upper_joints),
            h_tri=self.tripod.home_height,
            tool_offset=np.asarray(self.tool_offset, dtype=float),
        )

    def build(self, geo: Geometry | None = None) -> Robot:
        """The :class:`Robot` (on ``geo``, default :meth:`geometry`)."""
        return Robot(
            name=self.name,
            geometry=self.geometry() if geo is None else geo,
            leg_min=np.asarray(self.legs.min),
            leg_max=np.asarray(self.legs.max),
            v_max=np.asarray(self.actuators.v_max),
            a_max=np.asarray(self.actuators.a_max),
            j_max=None if self.actuators.j_max is None else np.asarray(self.actuators.j_max),
            f_max=None if self.actuators.f_max is None else np.asarray(self.actuators.f_max),
            bodies=() if self.bodies is None else self.bodies.bodies(),
            joint_max_angle=None if self.joints is None else self.joints.limits(),
            leg_diameter=self.legs.diameter,
        )


class MarginsSpec(_Strict):
    """Margins of the singularity-free condition: both ratios' lower bounds, the distance
    of every leg from its stroke limits (mm) and the fraction of each actuator's force limit
    kept in reserve (in [0, 1))."""

    det_hex_ratio: NonNegative = 0.1
    det_tri_ratio: NonNegative = 0.1
    stroke: NonNegativeMM = Field(0.0, description="mm")
    force: Fraction = Field(0.0, description="fraction of f_max in reserve")
    clearance: NonNegativeMM = Field(0.0, description="mm, between two legs' surfaces")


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
    """Control rate (Hz), the actuator limits overriding the robot's (mm/s, mm/s^2) and the
    TOPP-RA engine: ``native`` (numpy, :mod:`hybrid_opt.timing._topp`) or ``toppra`` (the
    library's own TOPPRA, the reference; needs the ``toppra`` extra, checked here)."""

    rate_hz: Annotated[
        float,
        BeforeValidator(_finite),
        _above(LIMITS["rate_hz_min"], " Hz (a control period of at most 1 s)", strict=False),
        Field(le=LIMITS["rate_hz"]),
    ] = 100.0
    v_max: PositiveNine | None = None
    a_max: PositiveNine | None = None
    j_max: PositiveNine | None = Field(None, description="mm/s^3, the jerk limit")
    engine: Literal["native", "toppra"] = "native"

    @field_validator("engine")
    @classmethod
    def _installed(cls, v):
        if v == "toppra" and importlib.util.find_spec("toppra") is None:
            raise ValueError(
                "toppra is not installed: install the extra (pip install 'hybrid_opt[toppra]') "
                "or use engine: native"
            )
        return v


class OptimalSpec(_Strict):
    """Options of the optimal planner (docs/planners.md)."""

    delta_per_freedom: Annotated[bool | Literal["auto"], BeforeValidator(_auto_or_bool)] = "auto"
    delta_control_points: int = Field(8, ge=4, le=40)
    offset_control_points: int = Field(10, ge=9, le=40)
    seed: Literal["nominal", "greedy"] = "nominal"
    max_rounds: int = Field(4, ge=1, le=20)
    max_iter: int = Field(300, ge=1, le=1000)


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
    payload: PayloadSpec | None = None
    gravity: Vec3 = Field((0.0, 0.0, -9810.0), description="mm/s^2, base frame")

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
