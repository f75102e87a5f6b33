"""The workspace kernel, run in the worker processes: the singularity-free condition
and normalised margin of every pose (mm, rad) at every Delta, and a chunk of grid poses
evaluated and formatted as rows of ``workspace.csv`` (CPU time in s)."""

from __future__ import annotations

import os
import time
from typing import Any

import numpy as np

from hybrid_opt.kinematics import leg_forces_batch
from hybrid_opt.runs._workspace_grid import Grid, Margins

__all__ = ["evaluate_chunk"]

_STATE: dict[str, Any] = {}


def _init_worker(robot, margins: Margins, grid: Grid, deltas: np.ndarray, diag: np.ndarray):
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    _STATE.update(robot=robot, margins=margins, grid=grid, deltas=deltas, diag=diag)


def _fmt_interval(bits: tuple[bool, ...], values: np.ndarray) -> str:
    runs, k, n = [], 0, len(bits)
    while k < n:
        if bits[k]:
            j = k
            while j + 1 < n and bits[j + 1]:
                j += 1
            runs.append(f"{values[k]:.6g}:{values[j]:.6g}")
            k = j + 1
        else:
            k += 1
    return ";".join(runs)


def evaluate_chunk(
    robot, margins: Margins, poses: np.ndarray, deltas: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The condition of every pose at every Delta.

    Parameters
    ----------
    robot : Robot
    margins : Margins
    poses : np.ndarray, shape (P, 6)
        mm, rad.
    deltas : np.ndarray, shape (K, 3)
        Split factors (z, alpha, beta), within ``margins.delta_bounds``.

    Returns
    -------
    ok : np.ndarray of bool, shape (P, K)
        Singularity-free (:func:`hybrid_opt.certify.check_poses`'s test).
    margin : np.ndarray, shape (P, K)
        The smallest normalised margin (>= 0 where ``ok``, up to the ratios' sign test).
    """
    p, k = poses.shape[0], deltas.shape[0]
    flat_poses, flat_deltas = np.repeat(poses, k, axis=0), np.tile(deltas, (p, 1))
    ev = robot.evaluate(flat_poses, flat_deltas)
    legs, rh, rt = ev["legs"], ev["det_hex_ratio"], ev["det_tri_ratio"]
    lo = robot.leg_min + margins.stroke
    hi = robot.leg_max - margins.stroke
    to_limit = np.minimum(legs - lo, hi - legs)  # (P K, 9) mm
    stroke_n = np.min(to_limit / (0.5 * (hi - lo)), axis=1)
    margin = np.minimum(
        stroke_n, np.minimum(rh - margins.det_hex_ratio, rt - margins.det_tri_ratio)
    )
    ok = (
        np.all(to_limit >= 0, axis=1)
        & (rh >= margins.det_hex_ratio)
        & (rt >= margins.det_tri_ratio)
        & (rh > 0)
        & (rt > 0)
    )
    if margins.force_caps is not None:  # static leg forces within their caps (N)
        caps = np.asarray(margins.force_caps)
        with np.errstate(divide="ignore", invalid="ignore"):
            size = np.abs(leg_forces_batch(robot.geometry, flat_poses, flat_deltas, margins.load))
        size = np.where(np.isnan(size), np.inf, size)
        ok &= np.all(size <= caps, axis=1)
        margin = np.minimum(margin, np.min(1.0 - size / caps, axis=1))
    return ok.reshape(p, k), margin.reshape(p, k)


def _chunk(lo: int, hi: int) -> dict[str, Any]:
    """Evaluate grid poses lo..hi-1 and format their CSV rows (in a worker)."""
    st = _STATE
    grid: Grid = st["grid"]
    deltas: np.ndarray = st["deltas"]
    diag: np.ndarray = st["diag"]  # indices of the scalar (diagonal) Deltas in ``deltas``
    t0 = time.process_time()  # CPU time: the machine may be shared
    poses = grid.poses(lo, hi)
    ok, margin = evaluate_chunk(st["robot"], st["margins"], poses, deltas)
    feasible = ok.any(axis=1)
    masked = np.where(ok, margin, -np.inf)
    best = np.where(feasible, np.argmax(masked, axis=1), np.argmax(margin, axis=1))
    rows = np.arange(poses.shape[0])
    margin_best = margin[rows, best]
    d_best = deltas[best]
    # sampled scalar intervals: one string per distinct pattern of admissible diagonal values
    diag_ok = ok[:, diag]
    values = deltas[diag, 0]
    if diag.size <= 62:
        codes = diag_ok.astype(np.int64) @ (np.int64(1) << np.arange(diag.size, dtype=np.int64))
        _, first, inv = np.unique(codes, return_index=True, return_inverse=True)
        texts = [_fmt_interval(tuple(diag_ok[i].tolist()), values) for i in first.tolist()]
        intervals = [texts[i] for i in inv.ravel().tolist()]
    else:  # a very fine Delta grid: format each row
        intervals = [_fmt_interval(tuple(r), values) for r in diag_ok.tolist()]
    per_freedom = deltas.shape[0] != diag.size
    cols = [poses[:, j].tolist() for j in range(6)]
    feas = feasible.astype(int).tolist()
    mb = margin_best.tolist()
    if per_freedom:
        dz, da, db = (d_best[:, j].tolist() for j in range(3))
        frac = ok.mean(axis=1).tolist()
        lines = [
            f"{x:.6g},{y:.6g},{z:.6g},{a:.6g},{b:.6g},{g:.6g},{f},{p:.6g},{q:.6g},{r:.6g},"
            f"{m:.6g},{fr:.6g},{iv}\n"
            for x, y, z, a, b, g, f, p, q, r, m, fr, iv in zip(
                *cols, feas, dz, da, db, mb, frac, intervals, strict=True
            )
        ]
    else:
        dbest = d_best[:, 0].tolist()
        lines = [
            f"{x:.6g},{y:.6g},{z:.6g},{a:.6g},{b:.6g},{g:.6g},{f},{d:.6g},{m:.6g},{iv}\n"
            for x, y, z, a, b, g, f, d, m, iv in zip(*cols, feas, dbest, mb, intervals, strict=True)
        ]
    return {
        "lo": lo,
        "text": "".join(lines),
        "feasible": feasible,
        "margin_best": margin_best.astype(np.float32),
        "per_delta": ok.sum(axis=0),
        "seconds": time.process_time() - t0,
    }
