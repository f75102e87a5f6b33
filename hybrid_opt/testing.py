"""Assertions a user can run on the tool's outputs: re-check a path CSV without the planner.

These re-derive what a planner claims from its written files alone (legs and ratios from the
CSV's poses and Deltas, the curve between samples rebuilt independently with scipy), so a
certified result can be checked by code that shares nothing with the planner but the model.
The project's own tests use them; so can a user before sending a path to a machine.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from hybrid_opt.errors import InputError
from hybrid_opt.outputs import read_path_csv
from hybrid_opt.paths import nominal_of

if TYPE_CHECKING:
    from hybrid_opt.problem import Problem

__all__ = [
    "DELTA",
    "POSE",
    "assert_csv_certified",
    "recheck_csv",
    "spline_between",
    "toppra_path",
    "toppra_reference",
]

POSE = ("x", "y", "z", "alpha", "beta", "gamma")
DELTA = ("delta_z", "delta_alpha", "delta_beta")

Between = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


def recheck_csv(
    problem: Problem, csv: dict, factor: int = 10, between: Between | None = None
) -> dict[str, Any]:
    """Re-check a path CSV without the planner.

    The legs and ratios are recomputed from the CSV's poses and Deltas and compared with its
    columns; the orientation must be nominal and the ends the problem's start and goal; then
    the limits are evaluated at the samples and on a grid ``factor`` times denser, along the
    curve ``between(u) -> (offsets (M, 3) mm, deltas (M, 3))`` (default: linear
    interpolation of the CSV's offsets and Deltas, the greedy path's definition), which must
    pass through the samples.

    Parameters
    ----------
    problem : Problem
    csv : dict
        Columns of a ``<method>_path.csv`` (:func:`~hybrid_opt.outputs.read_path_csv`).
    factor : int
    between : callable, optional

    Returns
    -------
    dict
        ``min_stroke`` (mm, to the physical limits), ``min_hex``, ``min_tri``,
        ``max_offset`` (mm) over samples and dense grid, and the CSV's ``deltas`` (N, 3).

    Raises
    ------
    AssertionError
        The CSV's columns disagree with the model, or the path leaves start, goal or the
        nominal orientation.
    """
    robot = problem.robot
    u = csv["u"]
    poses = np.column_stack([csv[k] for k in POSE])
    deltas = np.column_stack([csv[k] for k in DELTA])
    ev = robot.evaluate(poses, deltas)
    np.testing.assert_allclose(
        ev["legs"], np.column_stack([csv[f"l{i}"] for i in range(1, 10)]), rtol=1e-10
    )
    np.testing.assert_allclose(ev["det_hex_ratio"], csv["det_hex_ratio"], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(ev["det_tri_ratio"], csv["det_tri_ratio"], rtol=1e-9, atol=1e-12)
    nominal = nominal_of(problem).poses(u)
    np.testing.assert_allclose(poses[:, 3:], nominal[:, 3:], atol=1e-12)  # orientation nominal
    np.testing.assert_allclose(poses[0], problem.start, atol=1e-9)  # the start and goal kept
    np.testing.assert_allclose(poses[-1], problem.goal, atol=1e-9)
    offsets = poses[:, :3] - nominal[:, :3]
    ud = np.linspace(0, 1, (len(u) - 1) * factor + 1)
    dense = nominal_of(problem).poses(ud)
    if between is None:
        dense[:, :3] += np.column_stack([np.interp(ud, u, offsets[:, k]) for k in range(3)])
        dd = np.column_stack([np.interp(ud, u, deltas[:, k]) for k in range(3)])
    else:
        off_d, dd = between(ud)
        dense[:, :3] += off_d
        # the curve must pass through the CSV's samples
        off_s, d_s = between(u)
        np.testing.assert_allclose(off_s, offsets, atol=1e-9)
        np.testing.assert_allclose(d_s, deltas, atol=1e-12)
    evd = robot.evaluate(dense, dd)
    legs = np.vstack([ev["legs"], evd["legs"]])
    nominal_d = nominal_of(problem).poses(ud)
    return {
        "min_stroke": float(np.min(np.minimum(legs - robot.leg_min, robot.leg_max - legs))),
        "min_hex": float(min(ev["det_hex_ratio"].min(), evd["det_hex_ratio"].min())),
        "min_tri": float(min(ev["det_tri_ratio"].min(), evd["det_tri_ratio"].min())),
        "max_offset": float(np.max(np.linalg.norm(dense[:, :3] - nominal_d[:, :3], axis=1))),
        "deltas": deltas,
    }


def spline_between(summary: dict) -> Between:
    """The optimal planner's curve rebuilt from the control points in its summary
    (``c_delta``, ``c_off``), with scipy's B-splines, the documented knots (clamped, uniform,
    cubic) and the bump ``256 u^4 (1 - u)^4``: independent of the planner's own evaluation.
    """
    from scipy.interpolate import BSpline

    c_delta = np.asarray(summary["c_delta"], dtype=float)
    c_off = np.asarray(summary["c_off"], dtype=float)

    def knots(n):
        return np.r_[0.0, 0.0, 0.0, np.linspace(0, 1, n - 2), 1.0, 1.0, 1.0]

    sd = BSpline(knots(len(c_delta)), c_delta, 3)
    so = BSpline(knots(len(c_off)), c_off, 3)

    def between(u):
        d = sd(u)
        d = d if d.shape[1] == 3 else np.repeat(d, 3, axis=1)
        return (256 * (u * (1 - u)) ** 4)[:, None] * so(u), d

    return between


def assert_csv_certified(
    problem: Problem, path_csv: str | Path, summary: dict | None = None, factor: int = 10
) -> dict[str, Any]:
    """Assert that a written path is singularity-free with the problem's margins, from its
    CSV alone: at the samples and on a ``factor``-times denser grid of its curve (the optimal
    planner's splines when ``summary`` holds its control points, else linear between
    samples), the offset within ``detour.max_offset`` and Delta within ``delta_bounds``.

    Returns the figures of :func:`recheck_csv`.

    Raises
    ------
    AssertionError
    InputError
        ``path_csv`` is not a path CSV (a profile's: re-check it with
        :func:`hybrid_opt.verify`, which replays a profile as a controller does).
    """
    csv = read_path_csv(Path(path_csv))
    if "x" not in csv:
        kind = "a profile CSV" if "t" in csv else "not a path CSV"
        raise InputError(
            f"{path_csv}: {kind}: assert_csv_certified checks path CSVs (u, x..gamma, "
            "delta_z..delta_beta, l1..l9); hybrid_opt.verify(problem, file) checks either kind"
        )
    between = spline_between(summary) if summary and "c_delta" in summary else None
    chk = recheck_csv(problem, csv, factor, between)
    m = problem.margins
    assert chk["min_stroke"] >= m.stroke - 1e-9, f"stroke margin {chk['min_stroke']:.6g} mm"
    assert chk["min_hex"] >= m.det_hex_ratio, f"det_hex_ratio {chk['min_hex']:.6g}"
    assert chk["min_tri"] >= m.det_tri_ratio, f"det_tri_ratio {chk['min_tri']:.6g}"
    assert chk["max_offset"] <= problem.detour.max_offset + 1e-9, f"offset {chk['max_offset']}"
    lo, hi = problem.delta_bounds
    assert np.all((chk["deltas"] >= lo) & (chk["deltas"] <= hi)), "Delta outside delta_bounds"
    return chk


def toppra_path(problem: Problem, path):
    """A planned path's legs ``l(s)``, s = u in [0, 1], as toppra sees a geometric path (an
    ``AbstractGeometricPath``, importing toppra), with a tenth coordinate, s itself, whose
    speed limit caps ds/dt (near the ends of a septic path the legs hardly move with s and
    toppra's solver failed on fine grids without it): the path of the timing stage's
    ``toppra`` engine (:func:`hybrid_opt.timing._toppra_engine.legs_path`), evaluated here
    through the model at every call."""
    from hybrid_opt.timing._toppra_engine import legs_path

    return legs_path(_legs_of(problem, path))


def _legs_of(problem: Problem, path) -> Callable:
    """``s -> (l, dl/ds, d2l/ds2)`` (each (M, 9), mm) of a planned path, through the model."""
    if path.derivatives is None:
        raise ValueError(f"the {path.method} path is not twice differentiable in u")
    return lambda s: problem.robot.leg_derivatives(*path.derivatives(s))


def toppra_reference(problem: Problem, path, grid: np.ndarray, s_cap: float):
    """toppra's own TOPP-RA (interpolation discretisation, rest to rest) on ``grid`` under
    the problem's ``v_max`` (mm/s) and ``a_max`` (mm/s^2) and a cap on ds/dt ``s_cap``
    (1/s): an independent check of :mod:`hybrid_opt.timing._topp`, which the timing stage uses
    by default. The constraints are the ``toppra`` engine's
    (:func:`hybrid_opt.timing._toppra_engine.toppra_constraints`). Needs toppra
    (``toppra==0.6.10``, the ``toppra`` extra).

    Returns
    -------
    sd : np.ndarray, shape (N + 1,)
        ds/dt at the grid points, 1/s.
    controllable : np.ndarray, shape (N + 1, 2)
        toppra's controllable sets of (ds/dt)^2.
    duration : float
        Its ``ParametrizeConstAccel`` trajectory's duration, s.
    """
    from hybrid_opt.timing._toppra_engine import toppra_instance

    inst = toppra_instance(
        _legs_of(problem, path),
        grid,
        problem.v_max,
        problem.a_max,
        s_cap,
        parametrizer="ParametrizeConstAccel",
    )
    traj = inst.compute_trajectory(0.0, 0.0)
    if traj is None:
        raise RuntimeError(f"toppra failed: {inst.problem_data.return_code}")
    data = inst.problem_data
    return np.asarray(data.sd_vec), np.asarray(data.K), float(traj.duration)
