"""The workspace kernel, run in the worker processes: the singularity-free condition
and normalised margin of every pose (mm, rad) at every Delta, and a chunk of grid poses
evaluated and formatted as rows of ``workspace.csv`` (CPU time in s).

The joint angles (rad) and the legs' axis distances (mm) cost more than the rest of the
condition (about 1.5 and 2.5 times the legs and ratios), so they are evaluated lazily: each
only at the (pose, Delta) that pass every cheaper test, and then, for a pose with no
admissible Delta, at the Deltas whose margin so far (an upper bound of the full one) could
still be that pose's largest. The feasibility, the best Delta and its margin are those of
evaluating everything everywhere.
"""

from __future__ import annotations

import os
import time
from typing import Any

import numpy as np

from hybrid_opt.kinematics import (
    COMPILED_MIN,
    joint_angles_batch,
    leg_forces_batch,
    legs_and_ratios,
    pair_distances_batch,
)
from hybrid_opt.runs._workspace_grid import Grid, Margins
from hybrid_opt.runs._workspace_kernel import condition_kernel
from hybrid_opt.runs._workspace_proof import VERDICTS, proof_limits, prove_chunk

__all__ = ["evaluate_chunk"]

_STATE: dict[str, Any] = {}


def _init_worker(
    robot, margins: Margins, grid: Grid, deltas: np.ndarray, diag: np.ndarray, pool: bool = False
):
    """Set a process up to evaluate chunks; ``pool``: a pool worker of its own, whose malloc
    may be tuned (:func:`_keep_freed_memory`), not the caller's process."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    if pool:
        _keep_freed_memory()
    limits = proof_limits(robot, margins)
    _STATE.update(robot=robot, margins=margins, grid=grid, deltas=deltas, diag=diag, limits=limits)


def _keep_freed_memory() -> None:
    """In a pool worker: glibc's malloc told to serve arrays up to 32 MB from its heap and
    keep what is freed, not hand it back to the system, as it does by default with the
    chunks' tens of MB of arrays; each fresh page was then faulted in again (about 1 s of
    system time over the 10^6-pose map). The process's own symbols are searched (no
    ``ldconfig`` run); a C library without ``mallopt`` (musl, macOS) is left as it is."""
    import ctypes

    try:
        mallopt = ctypes.CDLL(None).mallopt
        mallopt(-3, 32 * 1024 * 1024)  # M_MMAP_THRESHOLD: glibc's largest
        mallopt(-1, 1024 * 1024 * 1024)  # M_TRIM_THRESHOLD
    except (OSError, AttributeError, TypeError):  # TypeError: no CDLL(None) (Windows)
        pass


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
        With joint limits or a leg diameter it is exact where ``ok`` and, for a pose with no
        ``ok`` entry, at its largest value; its other entries may be upper bounds (below
        that largest value for such a pose; see :func:`_joint_terms`).
    """
    p, k = poses.shape[0], deltas.shape[0]
    flat_poses, flat_deltas = np.repeat(poses, k, axis=0), np.tile(deltas, (p, 1))
    ok, margin = _evaluate_flat(robot, margins, flat_poses, flat_deltas, k)
    return ok.reshape(p, k), margin.reshape(p, k)


def _evaluate_flat(robot, margins: Margins, flat_poses, flat_deltas, k: int):
    """:func:`evaluate_chunk` on flat (pose, Delta) pairs, pose major with ``k`` per pose."""
    whole = condition_kernel(robot, margins) if len(flat_poses) >= COMPILED_MIN else None
    if whole is not None:  # the arithmetic below, compiled with the kinematics
        ok, margin = whole(flat_poses, flat_deltas, k)
    else:
        ev = legs_and_ratios(robot, flat_poses, flat_deltas)  # compiled for big chunks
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
    if margins.joint_limits is not None or margins.leg_diameter is not None:
        ok, margin = _joint_terms(robot, margins, flat_poses, flat_deltas, ok, margin, k)
    return ok, margin


def _joint_tests(robot, margins: Margins) -> list:
    """The joint-angle and clearance tests, cheaper first: each maps poses (n, 6) and deltas
    (n, 3) to ``(ok (n,), normalised margin (n,))``."""
    geo = robot.geometry
    tests = []
    if margins.joint_limits is not None:
        limits = np.asarray(margins.joint_limits)

        def angles(poses: np.ndarray, deltas: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            a = joint_angles_batch(geo, poses, deltas)  # (n, 18) rad
            ok = np.all(a <= limits, axis=1)
            a = np.where(np.isnan(a), np.inf, a)
            return ok, np.min(1.0 - a / limits, axis=1)

        tests.append(angles)
    if margins.leg_diameter is not None:
        diameter, clearance = margins.leg_diameter, margins.clearance

        def pairs(poses: np.ndarray, deltas: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            gap = pair_distances_batch(geo, poses, deltas) - diameter  # (n, 18) mm
            ok = np.all(gap >= clearance, axis=1)
            gap = np.where(np.isnan(gap), -np.inf, gap)
            # the reserve over the clearance margin, as a fraction of the diameter
            return ok, np.min((gap - clearance) / diameter, axis=1)

        tests.append(pairs)
    return tests


def _joint_terms(
    robot,
    margins: Margins,
    flat_poses: np.ndarray,
    flat_deltas: np.ndarray,
    ok: np.ndarray,
    margin: np.ndarray,
    k: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Add the joint-angle and clearance tests to ``ok`` and ``margin`` (both (P K,), pose
    major), evaluating them only where they can change the map.

    First each test runs where every earlier test passed: that makes ``ok`` exact. A pose
    with no admissible Delta reports its largest margin; an entry not yet given every test
    holds an upper bound of its margin, so the tests then run, for such poses, at the entries
    whose bound reaches the largest exact margin of their pose (first one per pose, the
    largest bound, then all that remain) until none does. Unevaluated entries then lie below
    their pose's largest, which is the full evaluation's, as is its first index.
    """
    tests = _joint_tests(robot, margins)
    ok, margin = ok.copy(), margin.copy()
    done = np.zeros((len(tests), ok.size), dtype=bool)

    def apply(t: int, idx: np.ndarray) -> None:
        if idx.size:
            t_ok, t_margin = tests[t](flat_poses[idx], flat_deltas[idx])
            ok[idx] &= t_ok
            margin[idx] = np.minimum(margin[idx], t_margin)
            done[t, idx] = True

    for t in range(len(tests)):  # the cheap filter: only where every earlier test passed
        apply(t, np.flatnonzero(ok))
    first = True
    while True:
        exact = done.all(axis=0).reshape(-1, k)
        m = margin.reshape(-1, k)
        infeasible = ~ok.reshape(-1, k).any(axis=1)
        best = np.where(exact, m, -np.inf).max(axis=1)
        pending = infeasible[:, None] & ~exact & (m >= best[:, None])
        if not pending.any():
            return ok, margin
        if first:  # the largest bound of each pose is most often its largest margin
            rows = np.flatnonzero(pending.any(axis=1))
            cols = np.argmax(np.where(pending[rows], m[rows], -np.inf), axis=1)
            idx = (rows * k + cols)[pending[rows, cols]]
            first = False
        else:
            idx = np.flatnonzero(pending)
        for t in range(len(tests)):  # skip entries a test has lowered below their pose's best
            idx = idx[margin[idx] >= best[idx // k]]
            apply(t, idx[~done[t, idx]])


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
    per_freedom = deltas.shape[0] != diag.size
    proof = prove_chunk(
        st["robot"],
        st["margins"],
        st["limits"],
        poses,
        feasible,
        d_best,
        ok[:, diag],
        deltas[diag, 0],
        per_freedom,
    )
    intervals = proof["intervals"]
    verdicts = [VERDICTS[v] for v in proof["verdict"].tolist()]
    wit = proof["witness"]
    pose_text = grid.pose_text(lo, hi)
    feas = feasible.astype(int).tolist()
    mb = margin_best.tolist()
    # the best Delta is a grid value: each of the K formatted once
    d_text = [[f"{v:.6g}" for v in deltas[:, j].tolist()] for j in range(3)]
    if per_freedom:
        dz, da, db = ([d_text[j][i] for i in best.tolist()] for j in range(3))
        wz, wa, wb = (_fmt_column(wit[:, j]) for j in range(3))
        frac = ok.mean(axis=1).tolist()
        lines = [
            f"{x},{f},{v},{p},{q},{r},{m:.6g},{fr:.6g},{w1},{w2},{w3},{iv}\n"
            for x, f, v, p, q, r, m, fr, w1, w2, w3, iv in zip(
                pose_text, feas, verdicts, dz, da, db, mb, frac, wz, wa, wb, intervals, strict=True
            )
        ]
    else:
        dbest = [d_text[0][i] for i in best.tolist()]
        lines = [
            f"{x},{f},{v},{d},{m:.6g},{w},{iv}\n"
            for x, f, v, d, m, w, iv in zip(
                pose_text, feas, verdicts, dbest, mb, _fmt_column(wit[:, 0]), intervals, strict=True
            )
        ]
    return {
        "lo": lo,
        "text": "".join(lines),
        "feasible": feasible,
        "margin_best": margin_best.astype(np.float32),
        "per_delta": ok.sum(axis=0),
        "verdict": proof["verdict"],
        "boxes": int(proof["boxes"].sum()),
        "seconds": time.process_time() - t0,
    }


def _fmt_column(values: np.ndarray) -> list[str]:
    """Witness Deltas as text: ``.6g`` where that reads back as the same float, else the
    shortest text that does (the very Delta proven or evaluated); empty where nan. Each
    distinct value is formatted once (most are grid values)."""
    if not values.size:
        return []
    # distinct bit patterns: -0.0 and 0.0 apart, as their texts are
    bits, inverse = np.unique(
        np.ascontiguousarray(values, dtype=float).view(np.int64), return_inverse=True
    )
    texts = []
    for v in bits.view(np.float64).tolist():
        if v != v:
            texts.append("")
        else:
            s = f"{v:.6g}"
            texts.append(s if float(s) == v else repr(v))
    return [texts[i] for i in inverse.ravel().tolist()]
