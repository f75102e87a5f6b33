"""Time-optimal actuator profiles of certified paths, with TOPP-RA (s, mm, mm/s, mm/s^2).

The nine-actuator path ``l(s)``, s = u in [0, 1], is evaluated with exact derivatives
through the model (:mod:`hybrid_opt.timing._legs`); TOPP-RA (:mod:`hybrid_opt.timing._topp`)
finds the fastest rest-to-rest time law under per-actuator speed and acceleration limits,
and the law of toppra's ``ParametrizeConstAccel`` (constant d2s/dt2 between grid points) is
the time law, corrected where it overshoots the limits between grid points
(:mod:`hybrid_opt.timing._law`).
Before anything is written, the profile is verified: speeds and accelerations within the
limits (tolerance :data:`~hybrid_opt.timing._verify.LIMIT_RTOL`) at every control period and
on a dense check of the law (:mod:`hybrid_opt.timing._dense`), at least 20 points per
control period of the law's time plus every knot (with both its intervals' accelerations),
legs on the certified path, and a replay through forward kinematics
(:mod:`hybrid_opt.timing._verify`). The derivatives of the legs are evaluated once per point
of the path (:class:`~hybrid_opt.timing._legs._LegCache`), shared by TOPP-RA's grid, the
dense check and the control periods. toppra itself (which imports matplotlib.pyplot and
scipy.interpolate) is not used to time a path; :func:`hybrid_opt.testing.toppra_reference`
runs it on the same path, to check against. With a jerk limit, the verified profile seeds
the jerk stage (:mod:`hybrid_opt.timing._jerk`).

Which path of a planner's result is timed (the greedy path is timed as its spline) is the
pipeline's business (:mod:`hybrid_opt.runs._pipeline`), not this module's.
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from hybrid_opt.errors import InputError, TimingError
from hybrid_opt.paths import PlannedPath, require_path
from hybrid_opt.problem import require_problem
from hybrid_opt.timing._forces import (
    checked_forces,
    dynamic_forces,
    static_forces,
)
from hybrid_opt.timing._law import _eval_law, _time_law, _verified_law
from hybrid_opt.timing._legs import _bounds, _LegCache
from hybrid_opt.timing._profile import Profile
from hybrid_opt.timing._verify import LIMIT_RTOL, MAX_ROWS, check_on_path

if TYPE_CHECKING:
    from hybrid_opt.problem import Problem

__all__ = [
    "GRID_PER_INTERVAL",
    "GRID_POINTS",
    "STILL_MM",
    "S_RATE_CAP",
    "S_RATE_CAPS",
    "default_grid_points",
    "time_optimal_profile",
]

#: TOPP-RA grid points along s: at least this many, and 8 per planning interval, so that the
#: grid resolves the path's features (a coarser grid leaves overshoots between grid points
#: that the correction of the law must absorb, and TOPP-RA's own law is further from the optimum)
GRID_POINTS = 201
GRID_PER_INTERVAL = 8
#: cap on ds/dt, as a multiple of the mean rate 1 / duration_lower_bound_s (see
#: hybrid_opt.timing._topp and testing.toppra_path)
S_RATE_CAP = 50.0
#: the caps tried in turn when TOPP-RA calls a path uncontrollable (see time_optimal_profile)
S_RATE_CAPS = (S_RATE_CAP, 20.0, 200.0, 10.0)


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
        (:func:`hybrid_opt.timing._jerk.jerk_limited_profile`), whose profile is returned.

    Raises
    ------
    InputError
        ``problem`` is not a Problem, ``path`` not a PlannedPath, or a limit or
        ``grid_points`` out of range.
    TimingError
        TOPP-RA failed (its return code is in the message), or the profile failed its
        verification.
    """
    require_problem(problem)
    require_path(path)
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
    # one sampling of the path serves the no-motion test and both reference durations
    if path.derivatives is None:
        raise TimingError(f"the {path.method} path is not twice differentiable in u")
    # every evaluation of the legs' derivatives goes through one cache (each point once):
    # this sampling, TOPP-RA's grid, the dense check and the control periods
    cache = _LegCache(robot, path)
    u = np.linspace(0.0, 1.0, 2001)
    legs0, dl0, ddl0 = cache(u)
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
    from hybrid_opt.timing._toppra_engine import topp_engine

    topp = topp_engine(problem, cache)  # timing.engine (toppra is imported here)
    t0 = time.perf_counter()
    grid = np.linspace(0.0, 1.0, grid_points or default_grid_points(len(path.u)))
    _, dl, ddl = cache(grid)
    # Where the legs hardly move (near a stop) nothing but the cap bounds ds/dt, and the
    # controllable sets are badly conditioned: a path found uncontrollable at one ds/dt cap
    # is timed at another (toppra, seen on a task segment whose Delta varies by 1e-6: failed
    # at 50 and 10^4, worked at 20 and 200, durations within 0.1 %); the caps are tried in
    # turn, the first one that works kept.
    extra = None if problem.force_limits is None else _force_rows(problem, path, grid)
    if extra is not None and np.any(np.abs(extra[2]) > extra[3]):
        # at rest already over a cap: no time law can help (TOPP-RA would only say that no
        # profile starts from rest)
        i, k = np.unravel_index(int(np.argmax(np.abs(extra[2]) / extra[3])), extra[2].shape)
        raise TimingError(
            f"the {path.method} path's static force of leg {k + 1} at u = {grid[i]:.4f} is "
            f"over its limit ({abs(extra[2][i, k]):.3f} > {extra[3][k]:.3f} N): not timed"
        )
    for cap in S_RATE_CAPS:
        s_cap = cap / max(lower, 1e-9)
        result = topp(grid, dl, ddl, v_max, a_max, s_cap, extra)
        if result.ok:
            break
    else:
        where = grid[result.stage] if result.stage is not None else float("nan")
        raise TimingError(
            f"TOPP-RA could not time the {path.method} path: {result.code.value} (from "
            f"s = {where:.4g}, at every ds/dt cap {', '.join(f'{c:g}' for c in S_RATE_CAPS)}; "
            "check that v_max and a_max are positive and that the path has no kink or stop "
            "that forces an infinite acceleration)"
        )
    toppra_time = time.perf_counter() - t0
    sd = result.sd
    ts, _ = _time_law(grid, sd)
    duration = float(ts[-1])
    if not np.isfinite(duration) or duration <= 0:
        raise TimingError(f"TOPP-RA returned a non-finite duration for the {path.method} path")
    if duration * problem.timing.rate_hz > MAX_ROWS:
        raise TimingError(
            f"the {path.method} profile would last {duration:.3g} s, over {MAX_ROWS:,} control "
            f"periods at {problem.timing.rate_hz:g} Hz: the path or the limits are not sensible"
        )
    try:
        law = _verified_law(cache, grid, sd, v_max, a_max, 1.0 / problem.timing.rate_hz)
    except TimingError as exc:
        raise TimingError(f"the {path.method} {exc}") from None
    if law.vr > 1 + LIMIT_RTOL or law.ar > 1 + LIMIT_RTOL:
        raise TimingError(
            f"the {path.method} profile breaks the limits (speed {law.vr:.6f}, acceleration "
            f"{law.ar:.6f} of the limit)"
        )
    forces, before = None, law.duration
    if problem.force_limits is not None:
        law, forces = _force_limited(problem, path, cache, grid, law, v_max, a_max, extra)
    leg_err, pos_err, ang_err = check_on_path(robot, path, law.s, law.legs, 1e-9, "")
    profile = Profile(
        t=law.times,
        u=law.s,
        legs=law.legs,
        speeds=law.v,
        accels=law.a,
        duration_s=law.duration,
        duration_naive_s=naive,
        duration_lower_bound_s=lower,
        time_stretch=law.duration / duration,
        max_speed_ratio=law.vr,
        max_accel_ratio=law.ar,
        max_leg_error=leg_err,
        replay_position_error=pos_err,
        replay_angle_error=ang_err,
        toppra_time_s=toppra_time,
        duration_toppra_s=duration,
        engine=problem.timing.engine,
        time_correction=law.correction,
        corrected_intervals=law.corrected_intervals,
        correction_rounds=law.rounds,
        evaluated_points=law.evaluated_points,
        **(
            {}
            if forces is None
            else _force_fields(forces, law.duration / before, rows=len(law.times))
        ),
    )
    if j_max is None:
        return profile
    from hybrid_opt.timing._jerk import jerk_limited_profile

    # with force limits the jerk stage bounds the forces in its NLP and checks them at the
    # very rows it returns (and on its dense grid): its profile carries them
    return jerk_limited_profile(problem, path, profile, grid, law.sd, v_max, a_max, j_max, s_cap)


def _force_rows(problem: Problem, path: PlannedPath, grid: np.ndarray) -> tuple:
    """TOPP-RA's second-order rows of the leg forces on ``grid``: ``f = A u'' + B u'^2 +
    C`` (N) from three evaluations of the moving load's forces (exact: f is affine in u''
    and in u'^2), within the caps ``(1 - margins.force) f_max``."""
    zeros, ones = np.zeros_like(grid), np.ones_like(grid)
    c = static_forces(problem, path, grid)
    a = dynamic_forces(problem, path, grid, zeros, ones) - c
    b = dynamic_forces(problem, path, grid, ones, zeros) - c
    return a, b, c, problem.force_limits


#: rounds of the uniform slowing for the force limits (each one exact at the checked points;
#: the next one checks the slowed law's own rows)
FORCE_ROUNDS = 4


def _force_limited(problem, path, cache, grid, law, v_max, a_max, rows):
    """The verified law slowed uniformly until the leg forces of the moving load keep within
    their caps at its rows and on both sides of every knot (where its acceleration jumps);
    returns the law and the :class:`~hybrid_opt.timing._forces.ForceCheck` of its points.

    ``rows`` are :func:`_force_rows` on ``grid``: at a knot the force is ``A u'' + B u'^2 +
    C`` exactly, so only the law's rows (between knots) are evaluated anew."""
    period = 1.0 / problem.timing.rate_hz
    a_k, b_k, c_k = (r[1:-1] for r in rows[:3])
    for _ in range(FORCE_ROUNDS):
        ts, acc = _time_law(grid, law.sd)
        s_r, sd_r, sdd_r = _eval_law(grid, law.sd, ts, acc, law.times)
        inner = slice(1, len(grid) - 1)
        u = np.concatenate([s_r, grid[inner], grid[inner]])
        rate2 = (law.sd[inner] ** 2)[:, None]
        with np.errstate(invalid="ignore"):  # inf * 0: no value, counted as inf below
            f = np.concatenate(
                [
                    dynamic_forces(problem, path, s_r, sd_r, sdd_r),
                    a_k * acc[:-1, None] + b_k * rate2 + c_k,
                    a_k * acc[1:, None] + b_k * rate2 + c_k,
                ]
            )
        c = np.concatenate([static_forces(problem, path, s_r), c_k, c_k])
        chk = checked_forces(problem, u, np.where(np.isnan(f), np.inf, f), c)
        # within the caps to the tolerance of the speed and acceleration limits (a stretch
        # of 1 + 1e-14 is TOPP-RA's rounding at a knot, not a force over its cap)
        if chk.stretch <= 1.0 + LIMIT_RTOL:
            return law, chk
        leg, u_at = chk.worst
        if not np.isfinite(chk.stretch):
            raise TimingError(
                f"the {path.method} path's static force of leg {leg} at u = {u_at:.4f} is "
                "over its limit: not timed"
            )
        law = _verified_law(cache, grid, law.sd / (chk.stretch * (1 + 1e-9)), v_max, a_max, period)
    raise TimingError(
        f"the {path.method} profile could not be slowed within the force limits in "
        f"{FORCE_ROUNDS} rounds (leg {leg} at u = {u_at:.4f})"
    )


def _force_fields(chk, stretch: float, rows: int) -> dict:
    """The Profile fields of a force check (its first ``rows`` points are the profile's)."""
    return {
        "forces": chk.forces[:rows],
        "max_dynamic_force_ratio": chk.ratio,
        "force_stretch": stretch,
    }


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
