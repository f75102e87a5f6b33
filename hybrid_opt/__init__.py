"""hybrid_opt: singularity-free, time-optimal motion planning for a hexapod carrying a tripod.

Units everywhere: mm, rad, s. Poses are ``[x, y, z, alpha, beta, gamma]`` of the end-effector
relative to home, ``R = Rx(alpha) Ry(beta) Rz(gamma)`` (see MODEL.md).

The public names below are loaded on first use (PEP 562): ``import hybrid_opt`` imports
none of the pipeline, so ``hybrid-opt check`` of a problem pays for none of the planners'
CasADi, SciPy, TOPP-RA or matplotlib (issue 9; a task through pass-through waypoints still
loads ``scipy.interpolate`` for its nominal path's ``PPoly``). ``from hybrid_opt import run``
and ``hybrid_opt.run`` work as before, and so does a submodule as an attribute
(``hybrid_opt.problem``).
"""

from __future__ import annotations

import sys
import types
from typing import TYPE_CHECKING

__version__ = "0.1.0"

# public name -> the module that defines it
_LAZY = {
    "Certificate": "hybrid_opt.certify",
    "certify": "hybrid_opt.certify",
    "HybridOptError": "hybrid_opt.errors",
    "InputError": "hybrid_opt.errors",
    "KinematicsError": "hybrid_opt.errors",
    "ProblemFileError": "hybrid_opt.errors",
    "TimingError": "hybrid_opt.errors",
    "PoseCheck": "hybrid_opt.feasibility",
    "Violation": "hybrid_opt.feasibility",
    "check_poses": "hybrid_opt.feasibility",
    "ForwardResult": "hybrid_opt.kinematics.forward",
    "forward_kinematics": "hybrid_opt.kinematics.forward",
    "PlannedPath": "hybrid_opt.path",
    "nominal_poses": "hybrid_opt.path",
    "sample_u": "hybrid_opt.path",
    "septic": "hybrid_opt.path",
    "RunResult": "hybrid_opt.pipeline",
    "run": "hybrid_opt.pipeline",
    "timing_path": "hybrid_opt.pipeline",
    "check_endpoints": "hybrid_opt.planners.endpoints",
    "plan_greedy": "hybrid_opt.planners.greedy",
    "nominal_path": "hybrid_opt.planners.nominal",
    "plan_nominal": "hybrid_opt.planners.nominal",
    "plan_optimal": "hybrid_opt.planners.optimal",
    "Problem": "hybrid_opt.problem",
    "load_problem": "hybrid_opt.problem",
    "load_robot": "hybrid_opt.problem",
    "Metrics": "hybrid_opt.results",
    "PlanResult": "hybrid_opt.results",
    "Status": "hybrid_opt.results",
    "Robot": "hybrid_opt.robot",
    "Profile": "hybrid_opt.timing",
    "time_optimal_profile": "hybrid_opt.timing",
}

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
]  # exactly the keys of _LAZY


def __getattr__(name: str):
    import importlib

    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value  # found once; later look-ups skip this hook
        return value
    if not name.startswith("_"):  # a submodule as an attribute: ``hybrid_opt.problem``
        try:
            return importlib.import_module(f"{__name__}.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"{__name__}.{name}":
                raise
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *_LAZY})


class _Package(types.ModuleType):
    """The package's module type: ``certify`` is a function and a submodule's name, and the
    import system binds each submodule on its package once it is loaded; the public name
    keeps the function (as when this file imported it eagerly), whichever comes first."""

    def __setattr__(self, name: str, value) -> None:
        if name in _SHADOWED and isinstance(value, types.ModuleType):
            return
        super().__setattr__(name, value)


_SHADOWED = frozenset(n for n, m in _LAZY.items() if m == f"{__name__}.{n}")
sys.modules[__name__].__class__ = _Package


if TYPE_CHECKING:  # the same names for type checkers and IDEs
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
    from hybrid_opt.timing import Profile, time_optimal_profile
