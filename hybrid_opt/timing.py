"""Time-optimal actuator profiles of certified paths, with TOPP-RA.

The nine-actuator path ``l(s)``, s = u in [0, 1], is evaluated with exact derivatives
through the model (:meth:`Robot.leg_derivatives`); TOPP-RA finds the fastest rest-to-rest
time law under per-actuator speed and acceleration limits, and toppra's
``ParametrizeConstAccel`` turns it into a trajectory. Before anything is written, the profile
is verified: speeds and accelerations within the limits at every control period and on a
dense grid of the law's time, 20 times the control rate plus the law's knots (tolerance
:data:`LIMIT_RTOL`; a uniform time stretch is applied if the constant-acceleration law
overshoots between TOPP-RA's grid points, and reported), legs on the certified path, and a
replay through forward kinematics.

Which path of a planner's result is timed (the greedy path is timed as its spline) is the
pipeline's business (:mod:`hybrid_opt.pipeline`), not this module's.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
import toppra.algorithm as algo
import toppra.constraint as constraint
from toppra.algorithm.algorithm import ParameterizationReturnCode
from toppra.interpolator import AbstractGeometricPath

from hybrid_opt.errors import InputError, KinematicsError, TimingError
from hybrid_opt.kinematics.forward import forward_kinematics
from hybrid_opt.path import PlannedPath

if TYPE_CHECKING:
    from hybrid_opt.problem import Problem
    from hybrid_opt.robot import Robot

__all__ = ["ActuatorPath", "Profile", "path_bounds", "replay", "time_optimal_profile"]

#: TOPP-RA grid points along s: at least this many, and 8 per planning interval, so that the
#: grid resolves the path's features (a coarser grid leaves overshoots between grid points
#: that the final time stretch must absorb)
GRID_POINTS = 201
GRID_PER_INTERVAL = 8
#: relative tolerance of the speed and acceleration checks
LIMIT_RTOL = 1e-9
#: the time stretch is made this much larger than the dense check asks for, so that the
#: control samples, which fall between the check's points, honour the limits too
STRETCH_SAFETY = 1e-6
#: cap on ds/dt, as a multiple of the mean rate 1 / duration_lower_bound_s (see ActuatorPath)
S_RATE_CAP = 50.0
#: the caps tried in turn when TOPP-RA calls a path uncontrollable (see time_optimal_profile)
S_RATE_CAPS = (S_RATE_CAP, 20.0, 200.0, 10.0)
#: the longest profile written, in control periods (e.g. 500 s at 100 Hz): the verification
#: evaluates 20 points per period, and a longer profile takes minutes on this machine; a
#: profile estimated longer is refused before TOPP-RA runs (a unit mistake in v_max, often)
MAX_ROWS = 50_000
#: points evaluated at once by the dense check (bounds its memory to ~100 MB)
DENSE_CHUNK = 100_000
#: the replay must reproduce the path's pose within these (mm, rad)
REPLAY_TOL = (1e-6, 1e-8)


class ActuatorPath(AbstractGeometricPath):
    """The actuator path ``l(s)`` of a planned path, for toppra; s in [0, 1].

    A tenth coordinate is s itself, so that a speed limit on it caps ds/dt (see
    :data:`S_RATE_CAP`): near the ends of a septic path the legs hardly move with s, TOPP-RA's
    admissible ds/dt grows without bound there, and on fine grids its solver then fails
    (``FailUncontrollable``, seen at 801 grid points on the paper's example).

    Parameters
    ----------
    robot : Robot
    path : PlannedPath
        Must provide ``derivatives`` (twice differentiable in u).
    """

    def __init__(self, robot: Robot, path: PlannedPath):
        if path.derivatives is None:
            raise TimingError(f"the {path.method} path is not twice differentiable in u")
        self.robot = robot
        self.planned = path

    def __call__(self, path_positions, order: int = 0) -> np.ndarray:
        s = np.atleast_1d(np.asarray(path_positions, dtype=float))
        scalar = np.ndim(path_positions) == 0
        if order not in (0, 1, 2):
            raise TimingError(f"order {order} is not supported (0, 1 or 2)")
        q, dq, ddq = self.planned.derivatives(np.clip(s, 0.0, 1.0))
        legs = self.robot.leg_derivatives(q, dq, ddq)[order]
        own = s if order == 0 else np.full_like(s, 1.0 if order == 1 else 0.0)
        out = np.column_stack([legs, own])
        return out[0] if scalar else out

    @property
    def dof(self) -> int:
        return 10

    @property
    def path_interval(self) -> np.ndarray:
        return np.array([0.0, 1.0])


@dataclass(frozen=True)
class Profile:
    """A verified time-optimal actuator profile.

    Attributes
    ----------
    t : np.ndarray, shape (K,)
        Times, s (one per control period, and the final instant).
    u : np.ndarray, shape (K,)
        Path parameter at those times.
    legs, speeds, accels : np.ndarray, shape (K, 9)
        mm, mm/s, mm/s^2 (exact time derivatives of the legs).
    duration_s : float
    duration_naive_s : float
        Shortest duration of the paper's time law u = t / T meeting both limits.
    duration_lower_bound_s : float
        The speed-limit bound: integral of max_i |dl_i/du| / v_max_i.
    time_stretch : float
        Uniform time stretch applied after TOPP-RA so that the sampled profile honours the
        limits (1.0 when none was needed).
    max_speed_ratio, max_accel_ratio : float
        Largest |v| / v_max and |a| / a_max found (control periods and the dense grid).
    max_leg_error : float
        Largest distance of a profile leg from the certified path's leg at the same u, mm.
    replay_position_error, replay_angle_error : float
        Largest end-effector error of the forward-kinematics replay, mm and rad.
    toppra_time_s : float
    jerks : np.ndarray, shape (K, 9), or None
        mm/s^3, when a jerk limit is set (the jerk stage, :mod:`hybrid_opt.jerk`).
    duration_jerk_free_s : float or None
        TOPP-RA's duration without the jerk limit (s), when one is set.
    max_jerk_ratio : float or None
        Largest |j| / j_max found (control periods and the dense grid).
    jerk_time_s : float or None
        Time of the jerk stage (NLP build, solve and verification), s.
    jerk_info : dict or None
        The jerk NLP's IPOPT status, iterations, build and solve times and grid intervals.
    """

    t: np.ndarray
    u: np.ndarray
    legs: np.ndarray
    speeds: np.ndarray
    accels: np.ndarray
    duration_s: float
    duration_naive_s: float
    duration_lower_bound_s: float
    time_stretch: float
    max_speed_ratio: float
    max_accel_ratio: float
    max_leg_error: float
    replay_position_error: float
    replay_angle_error: float
    toppra_time_s: float
    jerks: np.ndarray | None = None
    duration_jerk_free_s: float | None = None
    max_jerk_ratio: float | None = None
    jerk_time_s: float | None = None
    jerk_info: dict | None = None

    def table(self) -> np.ndarray:
        """The rows of ``<method>_profile.csv``: t, u, l1..l9, v1..v9, a1..a9 (and j1..j9
        when the profile has jerks)."""
        cols = [self.t, self.u, self.legs, self.speeds, self.accels]
        return np.column_stack(cols if self.jerks is None else [*cols, self.jerks])

    def summary(self) -> dict:
        return {
            "duration_s": self.duration_s,
            "duration_naive_s": self.duration_naive_s,
            "duration_lower_bound_s": self.duration_lower_bound_s,
            "time_stretch": self.time_stretch,
            "max_speed_ratio": self.max_speed_ratio,
            "max_accel_ratio": self.max_accel_ratio,
            "max_leg_error_mm": self.max_leg_error,
            "replay_position_error_mm": self.replay_position_error,
            "replay_angle_error_rad": self.replay_angle_error,
            "profile_rows": len(self.t),
            "toppra_time_s": self.toppra_time_s,
            **(
                {}
                if self.jerks is None
                else {
                    "duration_jerk_free_s": self.duration_jerk_free_s,
                    "max_jerk_ratio": self.max_jerk_ratio,
                    "jerk_time_s": self.jerk_time_s,
                    "jerk": self.jerk_info,
                }
            ),
        }


def path_bounds(
    robot: Robot, path: PlannedPath, v_max, a_max, n: int = 2001
) -> tuple[float, float]:
    """The naive duration (u = t / T) and the speed-limit lower bound, s."""
    u = np.linspace(0.0, 1.0, n)
    _, dl, ddl = robot.leg_derivatives(*path.derivatives(u))
    return _bounds(u, dl, ddl, v_max, a_max)


def _bounds(u, dl, ddl, v_max, a_max) -> tuple[float, float]:
    naive = max(float(np.max(np.abs(dl) / v_max)), float(np.sqrt(np.max(np.abs(ddl) / a_max))))
    rate = np.max(np.abs(dl) / v_max, axis=1)
    lower = float(np.sum(0.5 * (rate[1:] + rate[:-1]) * np.diff(u)))
    return naive, lower


def _time_law(grid: np.ndarray, sd: np.ndarray):
    """The constant-acceleration law of ParametrizeConstAccel: knot times and accelerations."""
    ds = np.diff(grid)
    dt = 2 * ds / (sd[:-1] + sd[1:])
    ts = np.concatenate([[0.0], np.cumsum(dt)])
    acc = 0.5 * (sd[1:] ** 2 - sd[:-1] ** 2) / ds
    return ts, acc


def _eval_law(grid, sd, ts, acc, t):
    """s, ds/dt, d2s/dt2 at times t (within [0, ts[-1]])."""
    k = np.clip(np.searchsorted(ts, t, side="right") - 1, 0, len(acc) - 1)
    dt = t - ts[k]
    s = grid[k] + sd[k] * dt + 0.5 * acc[k] * dt**2
    v = sd[k] + acc[k] * dt
    return np.clip(s, 0.0, 1.0), np.maximum(v, 0.0), acc[k]


def _limits(name: str, value) -> np.ndarray:
    """Actuator limits as an array (9,) of positive finite numbers (mm/s or mm/s^2)."""
    raw = np.asarray(value)
    if raw.dtype.kind not in "iuf":
        raise InputError(f"{name}: must be real numbers, got {raw.dtype}")
    arr = np.broadcast_to(raw.astype(float), (9,)) if raw.size in (1, 9) else None
    if arr is None or raw.ndim > 1:
        raise InputError(f"{name}: must be one number or nine, got shape {raw.shape}")
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise InputError(f"{name}: must be positive and finite, got {arr.tolist()}")
    return np.array(arr)


def default_grid_points(samples: int) -> int:
    """TOPP-RA grid points for a path planned at ``samples`` samples."""
    return max(GRID_POINTS, GRID_PER_INTERVAL * (samples - 1) + 1)


def time_optimal_profile(
    problem: Problem,
    path: PlannedPath,
    grid_points: int | None = None,
    v_max=None,
    a_max=None,
    j_max=None,
) -> Profile:
    """TOPP-RA profile of a certified path, verified before it is returned.

    Parameters
    ----------
    problem : Problem
        Supplies the robot, the limits (``v_max``, ``a_max``, mm/s and mm/s^2) and
        ``rate_hz``.
    path : PlannedPath
        A certified, twice-differentiable path.
    grid_points : int, optional
        TOPP-RA grid points along s in [0, 1] (default :func:`default_grid_points`).
    v_max, a_max, j_max : array_like, optional
        Overrides of the problem's limits (mm/s, mm/s^2, mm/s^3). With a jerk limit (this
        one or ``problem.j_max``), TOPP-RA's verified profile seeds the jerk stage
        (:func:`hybrid_opt.jerk.jerk_limited_profile`), whose profile is returned.

    Raises
    ------
    TimingError
        TOPP-RA failed (its return code is in the message), or the profile failed its
        verification.
    """
    robot = problem.robot
    v_max = _limits("v_max", problem.v_max if v_max is None else v_max)
    a_max = _limits("a_max", problem.a_max if a_max is None else a_max)
    j_max = problem.j_max if j_max is None else j_max
    j_max = None if j_max is None else _limits("j_max", j_max)
    if grid_points is not None and (
        isinstance(grid_points, bool)
        or not isinstance(grid_points, int | np.integer)
        or not 2 <= grid_points <= 100_001
    ):
        raise InputError(f"grid_points: must be an integer in [2, 100001], got {grid_points!r}")
    actuators = ActuatorPath(robot, path)
    # one sampling of the path serves the no-motion test and both reference durations
    u = np.linspace(0.0, 1.0, 2001)
    legs0, dl0, ddl0 = robot.leg_derivatives(*path.derivatives(u))
    if np.max(np.abs(legs0 - legs0[0])) < STILL_MM:
        still = _still_profile(legs0[-1])
        if j_max is None:
            return still
        return replace(still, jerks=np.zeros((1, 9)), duration_jerk_free_s=0.0, max_jerk_ratio=0.0)
    naive, lower = _bounds(u, dl0, ddl0, v_max, a_max)
    rate_hz = problem.timing.rate_hz
    if lower * rate_hz > MAX_ROWS:  # before TOPP-RA and before anything is allocated
        raise TimingError(
            f"the {path.method} profile would have at least {lower * rate_hz:,.0f} rows (it "
            f"lasts at least {lower:.4g} s at the speed limits, at {rate_hz:g} Hz): over the "
            f"limit of {MAX_ROWS:,}; check the units of v_max (mm/s) and a_max (mm/s^2), or "
            "lower timing.rate_hz"
        )
    t0 = time.perf_counter()
    grid = np.linspace(0.0, 1.0, grid_points or default_grid_points(len(path.u)))
    scheme = constraint.DiscretizationType.Interpolation
    alim = np.column_stack([-np.append(a_max, np.inf), np.append(a_max, np.inf)])
    # TOPP-RA's controllability sets are numerically fragile where the legs hardly move
    # (near a stop): a path it calls uncontrollable at one ds/dt cap is timed at another
    # (seen on a task segment whose Delta varies by 1e-6: fails at 50 and 10^4, works at 20
    # and 200, durations within 0.1 %); the caps are tried in turn, the first one kept.
    for cap in S_RATE_CAPS:
        s_cap = cap / max(lower, 1e-9)
        vlim = np.column_stack([-np.append(v_max, s_cap), np.append(v_max, s_cap)])
        cons = [
            constraint.JointVelocityConstraint(vlim),
            constraint.JointAccelerationConstraint(alim, discretization_scheme=scheme),
        ]
        instance = algo.TOPPRA(
            cons, actuators, gridpoints=grid, parametrizer="ParametrizeConstAccel"
        )
        try:
            traj = _quiet(instance.compute_trajectory, 0.0, 0.0)
        except (ValueError, ArithmeticError, RuntimeError) as exc:
            raise TimingError(f"TOPP-RA raised on the {path.method} path: {exc}") from None
        code = instance.problem_data.return_code
        if code == ParameterizationReturnCode.Ok and traj is not None:
            break
    else:
        raise TimingError(
            f"TOPP-RA could not time the {path.method} path: {code.value} (at every ds/dt cap "
            f"{', '.join(f'{c:g}' for c in S_RATE_CAPS)}; check that v_max and a_max are "
            "positive and that the path has no kink or stop that forces an infinite "
            "acceleration)"
        )
    toppra_time = time.perf_counter() - t0
    sd = np.asarray(instance.problem_data.sd_vec, dtype=float)
    ts, acc = _time_law(grid, sd)
    duration = float(ts[-1])
    if not np.isfinite(duration) or duration <= 0:
        raise TimingError(f"TOPP-RA returned a non-finite duration for the {path.method} path")
    if duration * problem.timing.rate_hz > MAX_ROWS:
        raise TimingError(
            f"the {path.method} profile would last {duration:.3g} s, over {MAX_ROWS:,} control "
            f"periods at {problem.timing.rate_hz:g} Hz: the path or the limits are not sensible"
        )
    if abs(duration - traj.duration) > 1e-9 * max(1.0, duration):
        raise TimingError("the constant-acceleration law disagrees with toppra's trajectory")

    def sample(times: np.ndarray, stretch: float):
        s, sdot, sddot = _eval_law(grid, sd, ts, acc, times / stretch)
        legs, dl, ddl = robot.leg_derivatives(*path.derivatives(s))
        v = dl * (sdot / stretch)[:, None]
        a = (ddl * sdot[:, None] ** 2 + dl * sddot[:, None]) / stretch**2
        return s, legs, v, a

    def ratios(times: np.ndarray, stretch: float) -> tuple[float, float]:
        vr = ar = 0.0
        for k in range(0, len(times), DENSE_CHUNK):
            _, _, v, a = sample(times[k : k + DENSE_CHUNK], stretch)
            vr = max(vr, float(np.max(np.abs(v) / v_max)))
            ar = max(ar, float(np.max(np.abs(a) / a_max)))
        return vr, ar

    # A uniform stretch k maps the law's time tau to t = k tau and scales v by 1/k, a by 1/k^2,
    # so k is found on a fixed, dense grid of tau: 20x the control rate, every knot of the
    # law and the instant just before each knot (s'' jumps there).
    n_dense = int(np.ceil(duration * problem.timing.rate_hz * 20)) + 2
    taus = np.unique(
        np.clip(
            np.concatenate([np.linspace(0.0, duration, n_dense), ts, ts - 1e-9 * duration]),
            0.0,
            duration,
        )
    )
    vr, ar = ratios(taus, 1.0)
    need = max(vr, np.sqrt(ar))
    stretch = need * (1.0 + STRETCH_SAFETY) if need > 1.0 else 1.0
    period = 1.0 / problem.timing.rate_hz
    for _ in range(5):
        total = duration * stretch
        times = np.arange(0.0, total, period)
        if total - times[-1] > 1e-12:
            times = np.append(times, total)
        s, legs, v, a = sample(times, stretch)
        dense_vr, dense_ar = ratios(taus * stretch, stretch)
        vr = max(float(np.max(np.abs(v) / v_max)), dense_vr)
        ar = max(float(np.max(np.abs(a) / a_max)), dense_ar)
        need = max(vr, np.sqrt(ar))
        if need <= 1.0 + LIMIT_RTOL:
            break
        stretch *= need * (1.0 + STRETCH_SAFETY)
    if vr > 1 + LIMIT_RTOL or ar > 1 + LIMIT_RTOL:
        raise TimingError(
            f"the {path.method} profile breaks the limits (speed {vr:.6f}, acceleration "
            f"{ar:.6f} of the limit)"
        )
    leg_err, pos_err, ang_err = check_on_path(robot, path, s, legs, 1e-9, "")
    profile = Profile(
        t=times,
        u=s,
        legs=legs,
        speeds=v,
        accels=a,
        duration_s=total,
        duration_naive_s=naive,
        duration_lower_bound_s=lower,
        time_stretch=stretch,
        max_speed_ratio=vr,
        max_accel_ratio=ar,
        max_leg_error=leg_err,
        replay_position_error=pos_err,
        replay_angle_error=ang_err,
        toppra_time_s=toppra_time,
    )
    if j_max is None:
        return profile
    from hybrid_opt.jerk import jerk_limited_profile

    return jerk_limited_profile(problem, path, profile, grid, sd, v_max, a_max, j_max, s_cap)


#: a path whose legs move less than this (mm, far below an actuator's resolution) is no
#: motion at all: nothing to time (TOPP-RA's solver fails on such paths)
STILL_MM = 1e-3


def _still_profile(end_legs: np.ndarray) -> Profile:
    """The profile of a path along which no leg moves (start = goal): one row at rest."""
    zeros = np.zeros((1, 9))
    return Profile(
        t=np.zeros(1),
        u=np.ones(1),
        legs=end_legs[None, :],
        speeds=zeros,
        accels=zeros,
        duration_s=0.0,
        duration_naive_s=0.0,
        duration_lower_bound_s=0.0,
        time_stretch=1.0,
        max_speed_ratio=0.0,
        max_accel_ratio=0.0,
        max_leg_error=0.0,
        replay_position_error=0.0,
        replay_angle_error=0.0,
        toppra_time_s=0.0,
    )


def check_on_path(
    robot: Robot, path: PlannedPath, s: np.ndarray, legs: np.ndarray, leg_tol: float, what: str
) -> tuple[float, float, float]:
    """A profile's legs (K, 9) at path parameters s (K,) on the certified path (within
    ``leg_tol`` mm) and a replay through forward kinematics (within :data:`REPLAY_TOL`);
    returns the three largest errors (mm, mm, rad).

    Raises
    ------
    TimingError
        The ``what`` profile (e.g. ``"jerk-limited "``) leaves its path.
    """
    poses, deltas = path.curve(s)
    leg_err = float(np.max(np.abs(robot.leg_lengths(poses, deltas) - legs)))
    pos_err, ang_err = replay(robot, legs, poses, deltas)
    if leg_err > leg_tol or pos_err > REPLAY_TOL[0] or ang_err > REPLAY_TOL[1]:
        raise TimingError(
            f"the {what}{path.method} profile leaves its path (legs {leg_err:.3g} mm, replay "
            f"{pos_err:.3g} mm, {ang_err:.3g} rad)"
        )
    return leg_err, pos_err, ang_err


def replay(
    robot: Robot, legs: np.ndarray, poses: np.ndarray, deltas: np.ndarray
) -> tuple[float, float]:
    """Forward kinematics of a profile's legs, each row from the previous row's set-point (as
    a controller would), against the path's poses; returns the largest errors (mm, rad)."""
    guess = np.vstack([poses[:1], poses[:-1]])
    guess_d = np.vstack([deltas[:1], deltas[:-1]])
    try:
        fk = forward_kinematics(robot, legs, guess, guess_d)
    except KinematicsError as exc:
        raise TimingError(f"replay of the profile failed: {exc}") from None
    err = fk.poses - poses
    return float(np.max(np.abs(err[:, :3]))), float(np.max(np.abs(err[:, 3:])))


def _quiet(fn, *args):
    """Run a toppra call with its logger's warnings captured (we report failures ourselves)."""
    tlog = logging.getLogger("toppra")
    level = tlog.level
    tlog.setLevel(logging.ERROR)
    try:
        return fn(*args)
    finally:
        tlog.setLevel(level)
