"""hybrid_opt: singularity-free, time-optimal motion planning for a hexapod carrying a tripod.

Units everywhere: mm, rad, s. Poses are ``[x, y, z, alpha, beta, gamma]`` of the end-effector
relative to home, ``R = Rx(alpha) Ry(beta) Rz(gamma)`` (see MODEL.md).
"""

from hybrid_opt.certify import Certificate, certify
from hybrid_opt.errors import (
    HybridOptError,
    InputError,
    KinematicsError,
    ProblemFileError,
    TimingError,
)
from hybrid_opt.feasibility import PoseCheck, Violation, check_poses
from hybrid_opt.kinematics.forward import ForwardResult, forward_kinematics
from hybrid_opt.path import PlannedPath, nominal_poses, sample_u, septic
from hybrid_opt.pipeline import RunResult, run, timing_path
from hybrid_opt.planners.endpoints import check_endpoints
from hybrid_opt.planners.greedy import plan_greedy
from hybrid_opt.planners.nominal import nominal_path, plan_nominal
from hybrid_opt.planners.optimal import plan_optimal
from hybrid_opt.problem import Problem, load_problem, load_robot
from hybrid_opt.results import Metrics, PlanResult, Status
from hybrid_opt.robot import Robot

__version__ = "0.1.0"

# The timing module imports toppra, which imports matplotlib.pyplot: load it on first use so
# that ``import hybrid_opt`` stays light.
_LAZY = {
    "Profile": "hybrid_opt.timing",
    "time_optimal_profile": "hybrid_opt.timing",
}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'hybrid_opt' has no attribute {name!r}")


__all__ = [
    "Certificate",
    "ForwardResult",
    "HybridOptError",
    "InputError",
    "KinematicsError",
    "Metrics",
    "PlanResult",
    "PlannedPath",
    "PoseCheck",
    "Problem",
    "ProblemFileError",
    "Profile",
    "Robot",
    "RunResult",
    "Status",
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
    "plan_greedy",
    "plan_nominal",
    "plan_optimal",
    "run",
    "sample_u",
    "septic",
    "time_optimal_profile",
    "timing_path",
]
