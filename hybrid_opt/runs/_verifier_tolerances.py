"""The tolerances of :func:`~hybrid_opt.runs.verify`'s checks (docs/verify.md lists each
check with its tolerance).
"""

from __future__ import annotations

__all__ = [
    "CLOCK_TOL_S",
    "FD_FORCE_TOL",
    "LIMIT_RTOL",
    "POSE_TOL_CURVE",
    "POSE_TOL_SAMPLES",
    "REPLAY_LEG_TOL",
    "ROUND_MM",
    "ROUND_RAD",
    "ROUND_RATIO",
    "UNDETERMINED",
]

#: relative tolerance of every limit (the timing stage's: its profiles reach their limits
#: up to rounding)
LIMIT_RTOL = 1e-9
#: a row's t must be k / rate within this (s)
CLOCK_TOL_S = 1e-9
#: the model's rounding at a limit: legs and clearances (mm), ratios, angles (rad)
ROUND_MM, ROUND_RATIO, ROUND_RAD = 1e-9, 1e-12, 1e-12
#: a replayed pose against the planner's own curve (mm, rad): forward kinematics converges to
#: 1e-10 mm in the legs (the timing stage's own replay tolerance)
POSE_TOL_CURVE = (1e-6, 1e-8)
#: ... against a cubic spline through the path CSV's samples (mm, rad): the spline's error
#: between 101 samples of the project's paths is below 2e-4 mm (measured; docs/verify.md)
POSE_TOL_SAMPLES = (1e-3, 1e-6)
#: a force recomputed by finite differences may exceed its cap by this share of f_max, on
#: top of the spread of the neighbouring estimates, before it fails (docs/verify.md)
FD_FORCE_TOL = 0.05
#: legs (mm) reproduced by a replayed pose and Delta within this
REPLAY_LEG_TOL = 1e-6
#: a tripod freedom (z mm, alpha, beta rad) smaller than this leaves its Delta undetermined
#: for the finite differences (the condition uses the exact split whatever it is)
UNDETERMINED = 1e-6
