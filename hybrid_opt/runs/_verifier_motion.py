"""The replayed motion of a profile: each row's legs through forward kinematics from the
row before, against the planned path, at start and goal, and through the singularity-free
condition at the rows and between them; and the forces of that motion by finite
differences, against their caps.
"""

from __future__ import annotations

import numpy as np

from hybrid_opt.certify import check_poses
from hybrid_opt.runs._verifier_condition import _condition_measures, _worst_condition
from hybrid_opt.runs._verifier_log import _above, _Measure, _Where
from hybrid_opt.runs._verifier_path import _between_rows, _ends
from hybrid_opt.runs._verifier_replay import _replayed, _sequential
from hybrid_opt.runs._verifier_table import LEGS, POSE, Table
from hybrid_opt.runs._verifier_tolerances import FD_FORCE_TOL, UNDETERMINED

__all__: list[str] = []  # the verification's own helpers, nothing public


def _replay_profile(log, problem, table: Table, t, u, where, reference, factor):
    legs = table.stack(LEGS)
    n = len(t)
    if reference is not None:
        guess, guess_d = reference[0](u)
    else:
        from hybrid_opt.paths import nominal_of

        guess = nominal_of(problem).poses(u)
        guess_d = np.tile(np.broadcast_to(np.asarray(problem.delta, float), 3), (n, 1))
    guess_d = np.asarray(guess_d, dtype=float)
    poses, q, failed = _sequential(problem, legs, guess, guess_d)
    q_legs = table.q(LEGS)
    safe, deltas, sens, replay = _replayed(
        problem, legs, q_legs, (poses, q, failed, guess, guess_d)
    )
    measures = [replay]
    detail = "no planned path to compare"
    if reference is not None:
        curve, (tol_mm, tol_rad), label = reference
        ref_p, _ = curve(u)
        e = np.abs(safe - ref_p)
        tol = np.array([tol_mm] * 3 + [tol_rad] * 3) + sens
        bad = ~(e <= tol) & ~failed[:, None]
        pos = _Measure(
            "position_error",
            bad[:, :3],
            e[:, :3] / tol[:, :3],
            e[:, :3],
            tol[:, :3],
            lambda k, v, lim: (
                f"replayed {POSE[k - 1]} {v:.3g} mm from the planned path (tolerance {lim:.3g} mm)"
            ),
            legs=False,
        )
        ang = _Measure(
            "angle_error",
            bad[:, 3:],
            e[:, 3:] / tol[:, 3:],
            e[:, 3:],
            tol[:, 3:],
            lambda k, v, lim: (
                f"replayed {POSE[k + 2]} {v:.3g} rad from the planned "
                f"path (tolerance {lim:.3g} rad)"
            ),
            legs=False,
        )
        measures += [pos, ang]
        detail = (
            f"pose error against {label}: largest {np.max(e[:, :3]):.3g} mm, "
            f"{np.max(e[:, 3:]):.3g} rad (tolerance {tol_mm:g} mm, {tol_rad:g} rad)"
        )
    log.record(
        "replay: forward kinematics of each row from the row before", where, measures, detail
    )
    _ends(log, problem, safe, sens, where, "replayed first and last rows at start and goal")
    chk = check_poses(problem, safe, deltas)
    log.record(
        "singularity-free at the replayed rows",
        where,
        _condition_measures(chk),
        _worst_condition(chk),
    )
    if n > 1:
        gaps = _Where.gaps(u, t, factor)
        _between_rows(log, problem, gaps, legs, q_legs, safe, deltas, factor)
    return safe, deltas, failed


def _fd_forces(log, problem, table: Table, t, u, poses, deltas, where):
    """The forces of the replayed motion: its pose and Delta differentiated in time by the
    quadratic through three rows (centred; at the ends the nearest three), against the caps,
    allowing the spread of the estimates of the neighbouring windows plus
    :data:`FD_FORCE_TOL` of f_max."""
    from hybrid_opt.kinematics import dynamic_forces_function

    n = len(t)
    if n < 4:
        log.note("fewer than 4 rows: forces not recomputed")
        return
    x = np.abs(poses[:, [2, 3, 4]])
    d = deltas.copy()
    for j in range(3):  # where a freedom is ~0 its Delta is noise: the nearest determined one
        ok = x[:, j] > UNDETERMINED
        if ok.any():
            d[:, j] = np.interp(np.arange(n), np.flatnonzero(ok), deltas[ok, j])
    qq = np.hstack([poses, d])

    def at(centre: np.ndarray, k: np.ndarray):
        """qd and qdd at rows k from the quadratic through rows centre - 1 .. centre + 1."""
        a, b, c = t[centre - 1], t[centre], t[centre + 1]
        ya, yb, yc = qq[centre - 1], qq[centre], qq[centre + 1]
        f01 = (yb - ya) / (b - a)[:, None]
        f12 = (yc - yb) / (c - b)[:, None]
        f012 = (f12 - f01) / (c - a)[:, None]
        x_ = t[k]
        return f01 + f012 * ((x_ - a) + (x_ - b))[:, None], 2 * f012

    rows = np.arange(n)
    own = np.clip(rows, 1, n - 2)
    fn = dynamic_forces_function(problem.robot.geometry, problem.load).map(n)

    def forces(centre):
        qd, qdd = at(centre, rows)
        with np.errstate(all="ignore"):
            return np.array(fn(qq.T, qd.T, qdd.T)).T

    f = forces(own)
    spread = np.zeros_like(f)
    for shift in (-1, 1, 2, -2):
        other = np.clip(own + shift, 1, n - 2)
        spread = np.maximum(spread, np.abs(forces(other) - f))
    caps, f_max = problem.force_limits, problem.robot.f_max
    size = np.where(np.isnan(f), np.inf, np.abs(f))
    tol = spread + FD_FORCE_TOL * f_max
    detail = f"largest |f| / f_max {np.max(size / f_max):.4f}"
    if table.has(["f1"]):
        diff = np.abs(f - table.stack([f"f{i}" for i in range(1, 10)]))
        i, j = np.unravel_index(int(np.argmax(diff)), diff.shape)
        detail += (
            f"; largest difference to the f columns {diff[i, j]:.3g} N (leg {j + 1}, "
            f"row {i}), median {np.median(diff):.3g} N"
        )
    log.record(
        "forces of the replayed motion (finite differences) within their caps",
        where,
        [
            _above(
                "dynamic_force",
                size,
                caps,
                tol,
                lambda k, v, lim: (
                    f"leg {k} force |f| {v:.4f} N recomputed from the replayed "
                    f"motion, above its cap {lim:.4f} N"
                ),
            )
        ],
        detail,
    )
