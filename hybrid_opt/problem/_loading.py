"""Loading robot and problem files (docs/model.md, "Robot file (YAML)" and "Problem file
(YAML)").

Files are read with :func:`hybrid_opt.problem.load_yaml_file` (at most 10 MB, UTF-8, YAML
1.2 numbers; anchors, aliases, duplicate keys, deep nesting and Python tags refused) and
validated with pydantic v2 (:mod:`hybrid_opt.problem._specs`); any error becomes a
:class:`~hybrid_opt.errors.ProblemFileError` whose one-line message names the file and the
dotted field. Lengths in mm, angles in rad, times in s.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from hybrid_opt.errors import ProblemFileError
from hybrid_opt.kinematics import Robot, degenerate_joints
from hybrid_opt.problem._messages import _validate
from hybrid_opt.problem._specs import ProblemSpec, RobotSpec
from hybrid_opt.problem._validated import Problem
from hybrid_opt.problem._yaml import load_yaml_file

__all__ = ["load_problem", "load_robot", "problem_from_dict", "robot_from_dict"]


#: the robot file's field of each Geometry joint set
_JOINT_FIELDS = {
    "base_joints": "hexapod.base_joints",
    "platform_joints": "hexapod.platform_joints",
    "lower_joints": "tripod.lower_joints",
    "upper_joints": "tripod.upper_joints",
}


def _read_yaml(path: Path) -> dict:
    return load_yaml_file(path)


def robot_from_dict(data: dict, source: str = "<inline>", prefix: str = "") -> Robot:
    """Validate a robot mapping (docs/model.md's robot file) and build the :class:`Robot`."""
    spec = _validate(RobotSpec, data, source, prefix)
    geo = spec.geometry()
    bad = degenerate_joints(geo)
    if bad is not None:
        raise ProblemFileError(source, prefix + _JOINT_FIELDS[bad[0]], bad[1])
    with np.errstate(all="ignore"):
        robot = spec.build(geo)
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
        The file is missing, not YAML, or breaks docs/model.md; the message names file and field.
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
        payload=None if spec.payload is None else spec.payload.body("E"),
        gravity=np.asarray(spec.gravity),
        wrench=np.asarray(spec.payload.wrench if spec.payload else (0.0,) * 6),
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
