"""Jerk-limited time-optimal actuator profiles along a certified path (s, mm, mm/s,
mm/s^2, mm/s^3).

TOPP-RA (:mod:`hybrid_opt.timing._time_optimal`) gives the fastest law under speed and
acceleration limits; its acceleration jumps between the limits. This stage keeps the same
geometric path ``l(s)``, s = u in [0, 1], and finds a law that honours a jerk limit too,
with a CasADi NLP (IPOPT, :mod:`hybrid_opt.timing._jerk_law`) seeded from TOPP-RA's law
(:mod:`hybrid_opt.timing._jerk_seed`).

The profile written is the C2 law through the NLP's nodes, verified like TOPP-RA's: speed,
acceleration and jerk within the limits (relative
:data:`~hybrid_opt.timing._verify.LIMIT_RTOL`) at every control period and on a dense grid
of the law's time (20x the control rate, every knot and the instant before it), after a
uniform time stretch if needed (speed / k, acceleration / k^2, jerk / k^3); legs on the
certified path; a replay through forward kinematics. With force limits the NLP bounds the
legs' dynamic forces at its nodes (:mod:`hybrid_opt.timing._forces`), and the verification
checks them at every row and on the same dense grid (their dynamic part scales by 1 / k^2:
the stretch is the largest of the four needs).
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from hybrid_opt.errors import TimingError
from hybrid_opt.timing._forces import dynamic_forces, force_check
from hybrid_opt.timing._jerk_law import solve_jerk_law
from hybrid_opt.timing._jerk_seed import _seed
from hybrid_opt.timing._legs import DENSE_CHUNK, _one_sided_derivatives, leg_derivatives3
from hybrid_opt.timing._verify import LIMIT_RTOL, MAX_ROWS, STRETCH_SAFETY, check_on_path

if TYPE_CHECKING:
    from hybrid_opt.paths import PlannedPath
    from hybrid_opt.problem import Problem
    from hybrid_opt.timing._profile import Profile

__all__ = [
    "JERK_INTERVALS",
    "JERK_PER_INTERVAL",
    "LEG_TOL",
    "S_TIME_CONSTANT",
    "jerk_intervals",
    "jerk_limited_profile",
]

#: grid intervals of the NLP along s: at least this many, and 2 per planning interval
JERK_INTERVALS = 200
JERK_PER_INTERVAL = 2
#: the s coordinate's own acceleration and jerk limits, as multiples of its speed cap over
#: the time constant ``S_TIME_CONSTANT * duration_lower_bound_s``: where no leg moves with s
#: (the ends of a septic path) they keep the NLP well scaled; no leg's limit depends on them
S_TIME_CONSTANT = 0.02


def jerk_intervals(samples: int) -> int:
    """NLP grid intervals for a path planned at ``samples`` samples."""
    return max(JERK_INTERVALS, JERK_PER_INTERVAL * (samples - 1))


def jerk_limited_profile(
    problem: Problem,
    path: PlannedPath,
    base: Profile,
    grid: np.ndarray,
    sd: np.ndarray,
    v_max: np.ndarray,
    a_max: np.ndarray,
    j_max: np.ndarray,
    s_cap: float,
    intervals: int | None = None,
) -> Profile:
    """The jerk-limited profile of a path, seeded from its verified TOPP-RA profile.

    Parameters
    ----------
    problem : Problem
        Supplies the robot and ``timing.rate_hz``.
    path : PlannedPath
        The certified path TOPP-RA timed; it must have a third derivative in u.
    base : Profile
        TOPP-RA's verified profile (its duration becomes ``duration_jerk_free_s``).
    grid, sd : np.ndarray
        TOPP-RA's grid along s and ds/dt there (1/s): the seed.
    v_max, a_max, j_max : np.ndarray, shape (9,)
        mm/s, mm/s^2, mm/s^3.
    s_cap : float
        The cap on ds/dt TOPP-RA used (1/s).
    intervals : int, optional
        NLP grid intervals (default :func:`jerk_intervals`).

    Returns
    -------
    Profile
        With ``jerks`` (K, 9) mm/s^3, ``duration_jerk_free_s``, ``max_jerk_ratio`` and
        ``jerk_time_s`` set; with force limits (``problem.force_limits``) also ``forces``
        (K, 9) N at the rows, ``max_dynamic_force_ratio`` (rows and dense grid) and
        ``force_stretch`` (the uniform slowing the forces of the NLP's law needed, 1.0:
        none).

    Raises
    ------
    TimingError
        The path has no third derivative, a static force is over its cap at a node, the NLP
        failed, or the profile failed its verification.
    """
    robot = problem.robot
    t0, c0 = time.perf_counter(), time.process_time()
    n = intervals or jerk_intervals(len(path.u))
    nodes = np.linspace(0.0, 1.0, n + 1)
    dl, ddl, right, left = _one_sided_derivatives(robot, path, nodes)
    if not all(np.all(np.isfinite(x)) for x in (dl, ddl, right, left)):
        raise TimingError(f"the {path.method} path's third derivative is not finite")
    tau = S_TIME_CONSTANT * max(base.duration_lower_bound_s, 1e-9)
    s_limits = (s_cap, s_cap / tau, s_cap / tau**2)
    forces = None if problem.force_limits is None else _force_rows(problem, path, nodes)
    if forces is not None and np.any(np.abs(forces[2]) > forces[3]):
        i, k = np.unravel_index(int(np.argmax(np.abs(forces[2]) / forces[3])), forces[2].shape)
        raise TimingError(
            f"the {path.method} path's static force of leg {k + 1} at u = {nodes[i]:.4f} is "
            f"over its limit ({abs(forces[2][i, k]):.3f} > {forces[3][k]:.3f} N): not timed"
        )
    seed = _seed(
        np.asarray(grid, float),
        np.asarray(sd, float),
        nodes,
        s_cap,
        (dl, ddl, right),
        (v_max, a_max, j_max, s_limits[1], s_limits[2]),
        forces=forces,
    )
    law, info = solve_jerk_law(
        dl, ddl, right, left, v_max, a_max, j_max, s_limits, seed, nodes, forces=forces
    )
    duration = law.duration
    rate_hz = problem.timing.rate_hz
    if not np.isfinite(duration) or duration <= 0 or duration * rate_hz > MAX_ROWS:
        raise TimingError(
            f"the jerk stage gave a duration of {duration:.4g} s for the {path.method} path"
        )

    def sample(times: np.ndarray, k: float):
        s, s1, s2, s3 = law(times / k)
        s1, s2, s3 = s1 / k, s2 / k**2, s3 / k**3
        legs, l1, l2, l3 = leg_derivatives3(robot, path, s)
        v = l1 * s1[:, None]
        a = l2 * (s1**2)[:, None] + l1 * s2[:, None]
        j = l3 * (s1**3)[:, None] + 3 * l2 * (s1 * s2)[:, None] + l1 * s3[:, None]
        return s, legs, v, a, j, s1, s2

    def ratios(v, a, j):
        return (
            float(np.max(np.abs(v) / v_max)),
            float(np.max(np.abs(a) / a_max)),
            float(np.max(np.abs(j) / j_max)),
        )

    def dense_unstretched():
        out, worst = np.zeros(3), None
        for c in range(0, len(taus), DENSE_CHUNK):
            s, _, v, a, j, s1, s2 = sample(taus[c : c + DENSE_CHUNK], 1.0)
            out = np.maximum(out, ratios(v, a, j))
            if forces is not None:
                chk = force_check(problem, path, s, s1, s2)
                dense_forces.append((chk.static, chk.forces - chk.static))
                worst = chk if worst is None or chk.stretch > worst.stretch else worst
        return out, worst

    # the dense grid of the law's own time: 20x the control rate, every knot and the instant
    # just before it (the jerk jumps at knots)
    n_dense = int(np.ceil(duration * rate_hz * 20)) + 2
    eps = 1e-9 * duration
    taus = np.unique(
        np.clip(
            np.concatenate([np.linspace(0.0, duration, n_dense), law.ts, law.ts - eps]),
            0.0,
            duration,
        )
    )
    # monotone in s: ds/dt >= 0 everywhere (up to rounding)
    _, sdot, _, _ = law(taus)
    if np.min(sdot) < -1e-9 * max(1.0, float(np.max(sdot))):
        raise TimingError(f"the jerk-limited law runs backwards along the {path.method} path")
    # a uniform stretch k divides speed, acceleration and jerk by k, k^2 and k^3 exactly,
    # and the dynamic part of the forces by k^2, so the dense grid is evaluated once
    dense_forces: list = []  # per chunk: (static, dynamic part) of the legs' forces, N
    dense0, worst = dense_unstretched()
    vr, ar, jr = dense0
    # the stretch the dense forces need (exact at the dense points), 1.0 without limits
    kf0 = 1.0 if worst is None else worst.stretch
    if not np.isfinite(kf0):
        leg, u_at = worst.worst
        raise TimingError(
            f"the {path.method} path's static force of leg {leg} at u = {u_at:.4f} is over "
            "its limit: not timed"
        )

    def dense(k: float):
        return dense0 / np.array([k, k**2, k**3])

    need = max(vr, np.sqrt(ar), np.cbrt(jr), kf0)
    stretch = need * (1.0 + STRETCH_SAFETY) if need > 1.0 else 1.0
    period = 1.0 / rate_hz
    kf, rows_chk = 1.0, None
    for _ in range(5):
        total = duration * stretch
        times = np.arange(0.0, total, period)
        if total - times[-1] > 1e-12:
            times = np.append(times, total)
        s, legs, v, a, j, s1, s2 = sample(times, stretch)
        vr, ar, jr = np.maximum(ratios(v, a, j), dense(stretch))
        need = max(vr, np.sqrt(ar), np.cbrt(jr))
        if forces is not None:
            rows_chk = force_check(problem, path, s, s1, s2)
            kf = max(rows_chk.stretch, kf0 / stretch)
        if need <= 1.0 + LIMIT_RTOL and kf <= 1.0:
            break
        stretch *= max(need, kf) * (1.0 + STRETCH_SAFETY)
    if max(vr, ar, jr) > 1.0 + LIMIT_RTOL:
        raise TimingError(
            f"the jerk-limited {path.method} profile breaks the limits (speed {vr:.6f}, "
            f"acceleration {ar:.6f}, jerk {jr:.6f} of the limit)"
        )
    if kf > 1.0:
        leg, u_at = rows_chk.worst if rows_chk.stretch > 1.0 else worst.worst
        raise TimingError(
            f"the jerk-limited {path.method} profile breaks the force limits: leg {leg} at "
            f"u = {u_at:.4f} needs the motion {kf:.6g}x slower"
        )
    leg_err, pos_err, ang_err = check_on_path(robot, path, s, legs, LEG_TOL, "jerk-limited ")
    force_fields = {}
    if rows_chk is not None:
        f_max = robot.f_max
        dense_ratio = max(
            float(np.max(np.abs(c + d / stretch**2) / f_max)) for c, d in dense_forces
        )
        force_fields = {
            "forces": rows_chk.forces,
            "max_dynamic_force_ratio": max(rows_chk.ratio, dense_ratio),
            "force_stretch": kf0,
        }
    return replace(
        base,
        t=times,
        u=s,
        legs=legs,
        speeds=v,
        accels=a,
        jerks=j,
        duration_s=total,
        duration_jerk_free_s=base.duration_s,
        time_stretch=stretch,
        max_speed_ratio=vr,
        max_accel_ratio=ar,
        max_jerk_ratio=jr,
        max_leg_error=leg_err,
        replay_position_error=pos_err,
        replay_angle_error=ang_err,
        jerk_time_s=time.perf_counter() - t0,
        jerk_info={**info, "intervals": n, "stage_cpu_s": time.process_time() - c0},
        **force_fields,
    )


def _force_rows(problem: Problem, path: PlannedPath, nodes: np.ndarray) -> tuple:
    """The jerk NLP's force rows at its nodes: each leg's force ``A sddot + B sdot^2 + C``
    (A, B: N s^2; C, the static force: N; each (N + 1, 9)) from three evaluations of the
    moving load's forces (exact: f is affine in sddot and in sdot^2), and the caps ``(1 -
    margins.force) f_max`` (9,), N."""
    zeros, ones = np.zeros_like(nodes), np.ones_like(nodes)
    c = dynamic_forces(problem, path, nodes, zeros, zeros)
    a = dynamic_forces(problem, path, nodes, zeros, ones) - c
    b = dynamic_forces(problem, path, nodes, ones, zeros) - c
    return a, b, c, problem.force_limits


#: the profile's legs must equal the model's legs at the path's poses within this, mm (the
#: replay's tolerance is _verify.REPLAY_TOL, shared)
LEG_TOL = 1e-6
