"""The checks of a profile CSV: its rows on the clock, the legs and the v, a, j and f
columns within their limits at the rows, the speeds, accelerations and jerks of linear
interpolation between rows, then the replayed motion (:mod:`._verifier_motion`) against
the planned path.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from hybrid_opt.runs._verifier_condition import _record_strokes
from hybrid_opt.runs._verifier_curve import _reference, _reference_of
from hybrid_opt.runs._verifier_log import _above, _Log, _Measure, _Where
from hybrid_opt.runs._verifier_motion import _fd_forces, _replay_profile
from hybrid_opt.runs._verifier_table import LEGS, Table, divided_differences
from hybrid_opt.runs._verifier_tolerances import CLOCK_TOL_S, LIMIT_RTOL, ROUND_RATIO

if TYPE_CHECKING:
    from hybrid_opt.problem import Problem

__all__: list[str] = []  # the verification's own helpers, nothing public


def _clock(log: _Log, problem: Problem, t, u, where: _Where, first_tick: int = 0) -> bool:
    """Rows on the k / rate clock, one a tick from ``first_tick``; returns whether t
    increases (the differences need it)."""
    rate = problem.timing.rate_hz
    n = len(t)
    tick = (first_tick + np.arange(n)) / rate
    off = t - tick
    bad = np.abs(off) > CLOCK_TOL_S
    limit = tick.copy()
    if n > 1 and bad[-1] and t[-2] < t[-1] <= tick[-1] + CLOCK_TOL_S:
        bad[-1] = False
        log.note(
            f"last row at t = {t[-1]:.6g} s, {1e3 * (t[-1] - tick[-2]):.3g} ms after the "
            f"clock's tick {tick[-2]:.6g} s (the exact end of the motion; a controller at "
            f"{rate:g} Hz reaches it at the next tick, {tick[-1]:.6g} s)"
        )
    increasing = bool(np.all(np.diff(t) > 0))
    back = np.zeros(n, dtype=bool)
    back[1:] = ~(np.diff(t) > 0)
    ms = [
        _Measure(
            "clock",
            bad[:, None],
            np.abs(off)[:, None],
            t[:, None],
            limit[:, None],
            lambda k, v, lim: (
                f"t = {v:.12g} s is not on the clock's tick {lim:.12g} s "
                f"(k / {rate:g} Hz, within {CLOCK_TOL_S:g} s)"
            ),
            legs=False,
        ),
        _Measure(
            "clock",
            back[:, None],
            back[:, None].astype(float),
            t[:, None],
            np.r_[t[:1], t[:-1]][:, None],
            lambda k, v, lim: f"t = {v:.12g} s does not follow the row before ({lim:.12g} s)",
            legs=False,
        ),
    ]
    du = np.r_[0.0, np.diff(u)]
    outside = ~((u >= -ROUND_RATIO) & (u <= 1 + ROUND_RATIO))
    ms.append(
        _Measure(
            "u",
            (du < 0)[:, None] | outside[:, None],
            np.abs(du)[:, None],
            u[:, None],
            np.zeros((n, 1)),
            lambda k, v, lim: f"u = {v:.12g} goes back or leaves [0, 1]",
            legs=False,
        )
    )
    log.record(f"rows on the clock (t = k / {rate:g} Hz), u increasing in [0, 1]", where, ms)
    return increasing


def _limits_at_rows(log, problem, table: Table, where: _Where):
    """The legs and the v, a, j and f columns at the rows."""
    _record_strokes(log, problem, table.stack(LEGS), where)
    limits = [("v", problem.v_max, "mm/s", "v_max"), ("a", problem.a_max, "mm/s^2", "a_max")]
    if table.has(["j1"]):
        if problem.j_max is None:
            log.note("the j1..j9 columns are not checked: the problem sets no j_max")
        else:
            limits.append(("j", problem.j_max, "mm/s^3", "j_max"))
    if table.has(["f1"]):
        if problem.force_limits is None:
            log.note("the f1..f9 columns are not checked: the robot sets no f_max")
        else:
            limits.append(("f", problem.force_limits, "N", "the caps"))
    for col, lim, unit, name in limits:
        cols = [f"{col}{i}" for i in range(1, 10)]
        vals = np.abs(table.stack(cols))
        tol = LIMIT_RTOL * lim + table.q(cols)
        ratio = float(np.max(vals / lim))
        log.record(
            f"{col}1..{col}9 columns within {name}",
            where,
            [
                _above(
                    col,
                    vals,
                    lim,
                    tol,
                    lambda k, v, li, c=col, un=unit, nm=name: (
                        f"leg {k} |{c}| {v:.6g} {un} above {nm} {li:.6g} {un}"
                    ),
                )
            ],
            f"largest |{col}| / {'cap' if col == 'f' else name} {ratio:.6f}",
        )


def _between_rows_limits(log, problem, table: Table, t, u):
    """The legs' divided differences in time within the limits: what linear interpolation
    between rows gives a controller."""
    legs, q = table.stack(LEGS), table.q(LEGS)
    checks = [
        (1, "speed", problem.v_max, "mm/s", "v_max", 0.5),
        (2, "acceleration", problem.a_max, "mm/s^2", "a_max", 1.0),
    ]
    if problem.j_max is not None:
        checks.append((3, "jerk", problem.j_max, "mm/s^3", "j_max", 1.5))
    for order, name, lim, unit, lname, centre in checks:
        if len(t) <= order:
            log.note(f"fewer than {order + 1} rows: no {name} between rows")
            continue
        value, err = divided_differences(t, legs, q, order)
        where = _Where.windows(u, t, order, centre)
        ratio = float(np.max(np.abs(value) / lim))
        span = "two rows" if order == 1 else f"{order + 1} rows"
        log.record(
            f"{name} under linear interpolation (differences over {span})",
            where,
            [
                _above(
                    name,
                    np.abs(value),
                    lim,
                    LIMIT_RTOL * lim + err,
                    lambda k, v, li, n=name, un=unit, ln=lname: (
                        f"leg {k} {n} {v:.6g} {un} above {ln} {li:.6g} {un}"
                    ),
                )
            ],
            f"largest |{name}| / {lname} {ratio:.6f}",
        )


def _verify_profile(
    problem, table: Table, log: _Log, factor: int, beside, method, *, first_tick=0, planned=None
) -> None:
    """The checks of a profile (a task's segment: its rows from the tick ``first_tick``, its
    planned path's rows and summary entry ``planned``, a pair, in place of ``beside``)."""
    t, u = table.values["t"], table.values["u"]
    rows = _Where.rows(u, t)
    increasing = _clock(log, problem, t, u, rows, first_tick)
    _limits_at_rows(log, problem, table, rows)
    if increasing:
        _between_rows_limits(log, problem, table, t, u)
    else:
        log.note("t does not increase: no differences between rows")
    if planned is not None:
        reference = _reference_of(problem, *planned, method, log)
    else:
        reference = _reference(problem, table, beside, method, log)
        if beside is None:
            log.note("no planned path CSV beside the profile: no pose error")
    poses, deltas, failed = _replay_profile(log, problem, table, t, u, rows, reference, factor)
    if problem.force_limits is not None:
        if increasing and not failed.any():
            _fd_forces(log, problem, table, t, u, poses, deltas, rows)
        else:
            log.note("forces not recomputed: the replay or the clock failed")
