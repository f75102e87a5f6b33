"""hybrid_opt: singularity-free, time-optimal motion planning for a hexapod carrying a tripod.

Units everywhere: mm, rad, s. Poses are ``[x, y, z, alpha, beta, gamma]`` of the end-effector
relative to home, ``R = Rx(alpha) Ry(beta) Rz(gamma)`` (see MODEL.md).
"""

from hybrid_opt.certify import Certificate, PlannedPath, PlanResult, certify
from hybrid_opt.errors import (
    HybridOptError,
    InputError,
    KinematicsError,
    PlanningError,
    ProblemFileError,
    TimingError,
)
from hybrid_opt.feasibility import PoseCheck, Violation, check_poses
from hybrid_opt.kinematics.forward import ForwardResult, forward_kinematics
from hybrid_opt.path import nominal_poses, sample_u, septic
from hybrid_opt.planners.endpoints import check_endpoints
from hybrid_opt.planners.nominal import nominal_path, plan_nominal
from hybrid_opt.problem import Problem, load_problem, load_robot
from hybrid_opt.robot import Robot

__version__ = "0.1.0"

__all__ = [
    "Certificate",
    "ForwardResult",
    "HybridOptError",
    "InputError",
    "KinematicsError",
    "PlanResult",
    "PlannedPath",
    "PlanningError",
    "PoseCheck",
    "Problem",
    "ProblemFileError",
    "Robot",
    "TimingError",
    "Violation",
    "certify",
    "check_endpoints",
    "check_poses",
    "forward_kinematics",
    "load_problem",
    "load_robot",
    "nominal_path",
    "nominal_poses",
    "plan_nominal",
    "sample_u",
    "septic",
]
