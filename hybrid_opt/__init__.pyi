# The public API of hybrid_opt, declared once: lazy_loader.attach_stub reads this file to
# load each name on first use, and type checkers read it as the package's interface.
from . import (
    certify,
    errors,
    kinematics,
    outputs,
    paths,
    planners,
    problem,
    results,
    runs,
    testing,
    timing,
)
from .certify import Certificate, PoseCheck, Violation, certify_path, check_poses
from .errors import (
    HybridOptError,
    InputError,
    KinematicsError,
    ProblemFileError,
    TimingError,
    WorkersError,
)
from .kinematics import ForwardResult, Robot, forward_kinematics
from .paths import PlannedPath, nominal_poses, sample_u, septic
from .planners import check_endpoints, nominal_path, plan_greedy, plan_nominal, plan_optimal
from .problem import Problem, load_problem, load_robot
from .results import MethodRun, Metrics, PlanResult, RunResult, Status, TimingOutcome
from .runs import VerifyReport, run, timing_path, verify
from .timing import Profile, time_optimal_profile

__version__: str
