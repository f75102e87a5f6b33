"""Workspace maps: which poses of a grid are singularity-free, for which split factor.

``hybrid-opt workspace ROBOT_OR_PROBLEM --grid x=lo:hi:n ...`` evaluates every grid pose
at every value of a Delta grid with the vectorised numeric model
(:meth:`hybrid_opt.kinematics.Robot.evaluate`), in chunks of poses spread over worker
processes, and writes ``workspace.csv`` (one row per pose), ``workspace.json`` (the grid,
the margins, the reachable fraction per Delta, the timings) and two figures.

The condition is :func:`hybrid_opt.certify.check_poses`'s: every leg within
``[l_min + stroke, l_max - stroke]``, ``det_hex_ratio >= margins.det_hex_ratio``,
``det_tri_ratio >= margins.det_tri_ratio``, both ratios positive. Margins come from a
problem file, or for a robot file are a problem's defaults (both ratios 0.1, stroke 0 mm,
Delta in [0, 1]). The *normalised margin* of a pose at a Delta is the smallest of the leg
distances to their limits (less the stroke margin) divided by half the stroke range, and
of ``det_hex_ratio - eps_hex`` and ``det_tri_ratio - eps_tri`` (as
:meth:`hybrid_opt.certify.PoseCheck.worst`); it is >= 0 where the pose is admissible.

**The Delta intervals are sampled**, not proven: ``delta_intervals`` joins runs of
consecutive admissible grid values (``lo:hi`` are grid values; a true interval may reach
up to one grid step further, and a window narrower than a step can be missed).
``hybrid-opt check`` gives proven intervals at a problem's start and goal
(:func:`hybrid_opt.certify.delta_admissible_set`, about 0.05 s per pose: too slow for a map).

Limits (:data:`MAX_POSES`, :data:`MAX_EVALUATIONS`) are checked before any work, and a
refusal states the estimate.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

from hybrid_opt._runtime.atomic import write_atomic
from hybrid_opt.errors import InputError

__all__ = [
    "AXES",
    "MAX_EVALUATIONS",
    "MAX_POSES",
    "Grid",
    "Margins",
    "WorkspaceResult",
    "evaluate_chunk",
    "parse_grid",
    "run_workspace",
]

#: pose axes of the grid, in the column order of a pose: mm, mm, mm, rad, rad, rad
AXES = ("x", "y", "z", "alpha", "beta", "gamma")
#: most grid poses (rows of workspace.csv, about 90 bytes each)
MAX_POSES = 2_000_000
#: most (pose, Delta) evaluations: about 25-40 s on this 2-core machine
MAX_EVALUATIONS = 60_000_000
#: evaluations per second per core assumed by a refusal's estimate (measured 0.9-1.2 M)
_RATE_ESTIMATE = 1.0e6
_CHUNK_POSES = 8192
_MAX_AXIS = 10_000
_POS_LIMIT, _ANG_LIMIT = 10_000.0, 2 * math.pi


@dataclass(frozen=True)
class Margins:
    """The singularity-free condition's margins: ratios (dimensionless), stroke (mm), and
    the bounds of Delta."""

    det_hex_ratio: float = 0.1
    det_tri_ratio: float = 0.1
    stroke: float = 0.0
    delta_bounds: tuple[float, float] = (0.0, 1.0)


@dataclass(frozen=True)
class Grid:
    """A pose grid: the values of each axis (a fixed axis has one value).

    Attributes
    ----------
    axes : tuple of tuple of float
        For x, y, z (mm), alpha, beta, gamma (rad), in that order.
    """

    axes: tuple[tuple[float, ...], ...]

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(a) for a in self.axes)

    @property
    def size(self) -> int:
        return math.prod(self.shape)

    def poses(self, lo: int, hi: int) -> np.ndarray:
        """Poses ``lo..hi-1`` of the grid (C order over x, y, z, alpha, beta, gamma), (n, 6)."""
        idx = np.unravel_index(np.arange(lo, hi), self.shape)
        return np.stack([np.asarray(a)[i] for a, i in zip(self.axes, idx, strict=True)], axis=1)


def _axis_values(name: str, spec: str) -> tuple[float, ...]:
    parts = spec.split(":")
    try:
        nums = [float(p) for p in parts]
    except ValueError:
        raise InputError(f"--grid {name}={spec[:60]}: give lo:hi:n or one value") from None
    if len(nums) == 1:
        vals = (nums[0],)
    elif len(nums) == 3:
        lo, hi, n = nums
        if not n.is_integer() or not 1 <= n <= _MAX_AXIS:
            raise InputError(f"--grid {name}: n must be an integer in 1..{_MAX_AXIS}, got {n:g}")
        if hi < lo or (n == 1 and hi != lo):
            raise InputError(f"--grid {name}: need lo <= hi (and lo == hi for n = 1)")
        vals = tuple(np.linspace(lo, hi, int(n)).tolist())
    else:
        raise InputError(f"--grid {name}={spec[:60]}: give lo:hi:n or one value")
    limit = _POS_LIMIT if name in AXES[:3] else _ANG_LIMIT
    if not all(math.isfinite(v) and abs(v) <= limit for v in vals):
        unit = "mm" if name in AXES[:3] else "rad"
        raise InputError(f"--grid {name}: values must be finite and within +-{limit:g} {unit}")
    return vals


def parse_grid(specs: Sequence[str], orientation: str | Sequence[float] = (0.0, 0.0, 0.0)) -> Grid:
    """Build a :class:`Grid` from ``axis=lo:hi:n`` (or ``axis=value``) strings.

    Parameters
    ----------
    specs : sequence of str
        Each ``x``, ``y``, ``z`` (mm) or ``alpha``, ``beta``, ``gamma`` (rad) at most once;
        ``n`` values from ``lo`` to ``hi`` inclusive. An axis not given is 0 (positions) or
        the ``orientation``'s value (angles).
    orientation : str or sequence of float
        ``"a,b,g"`` (rad) for the angles not on the grid.

    Raises
    ------
    InputError
        An unknown or repeated axis, a malformed range, values out of bounds.
    """
    if isinstance(orientation, str):
        try:
            orient = [float(v) for v in orientation.split(",")]
        except ValueError:
            orient = []
        if len(orient) != 3:
            raise InputError(f"--orientation {orientation[:60]}: give alpha,beta,gamma in rad")
    else:
        orient = [float(v) for v in orientation]
    if not all(math.isfinite(v) and abs(v) <= _ANG_LIMIT for v in orient):
        raise InputError("--orientation: angles must be finite and within +-2 pi rad")
    values: dict[str, tuple[float, ...]] = {}
    for spec in specs:
        name, eq, rng = spec.partition("=")
        name = name.strip().lower()
        if not eq or name not in AXES:
            raise InputError(f"--grid {spec[:60]}: give AXIS=lo:hi:n, AXIS one of {AXES}")
        if name in values:
            raise InputError(f"--grid {name}: given twice")
        values[name] = _axis_values(name, rng.strip())
    defaults = {"x": (0.0,), "y": (0.0,), "z": (0.0,)}
    defaults.update({a: (v,) for a, v in zip(AXES[3:], orient, strict=True)})
    return Grid(tuple(values.get(a, defaults[a]) for a in AXES))


def _delta_grid(mode: str, n: int | None, bounds: tuple[float, float]) -> np.ndarray:
    """The Delta values to try, (K, 3): a scalar grid on the diagonal, or the full
    per-freedom product (the diagonal's values among them)."""
    if mode not in ("scalar", "per-freedom"):
        raise InputError(f"--delta: {mode!r}: give scalar or per-freedom")
    lo, hi = bounds
    if mode == "scalar":
        k = 21 if n is None else n
        if isinstance(k, bool) or not 2 <= k <= 1001:
            raise InputError(f"--deltas: {k}: give 2..1001 values for a scalar Delta")
        d = np.linspace(lo, hi, k)
        return np.repeat(d[:, None], 3, axis=1)
    k = 6 if n is None else n
    if isinstance(k, bool) or not 2 <= k <= 21:
        raise InputError(f"--deltas: {k}: give 2..21 values per freedom")
    d = np.linspace(lo, hi, k)
    return np.stack(np.meshgrid(d, d, d, indexing="ij"), axis=-1).reshape(-1, 3)


# --- the kernel (runs in the worker processes) ------------------------------------------------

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
    ev = robot.evaluate(np.repeat(poses, k, axis=0), np.tile(deltas, (p, 1)))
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


# --- the command ------------------------------------------------------------------------------


@dataclass(frozen=True)
class WorkspaceResult:
    """The outcome of :func:`run_workspace`.

    Attributes
    ----------
    out : Path
    poses : int
        Grid poses.
    deltas : int
        Delta values tried per pose (K for a scalar grid, K^3 per freedom).
    feasible : int
        Poses singularity-free for some Delta of the grid.
    evaluations : int
        ``poses * deltas``.
    compute_s : float
        Wall time of the evaluation (workers' start included), s.
    wall_s : float
        The whole command, files and figures included, s.
    cpu_s : float
        CPU time the workers spent in the kernel (evaluation and formatting), s.
    workers : int
    """

    out: Path
    poses: int
    deltas: int
    feasible: int
    evaluations: int
    compute_s: float
    wall_s: float
    cpu_s: float
    workers: int

    @property
    def poses_per_s_per_core(self) -> float:
        """Grid poses (each at every Delta) per CPU second of the kernel on one core."""
        return self.poses / self.cpu_s if self.cpu_s > 0 else float("inf")

    def line(self) -> str:
        """One line for the terminal."""
        return (
            f"workspace: {self.poses} poses x {self.deltas} Deltas = {self.evaluations} "
            f"evaluations; {self.feasible} feasible ({self.feasible / self.poses:.1%}); "
            f"{self.compute_s:.1f} s on {self.workers} worker(s) "
            f"({self.poses_per_s_per_core:,.0f} poses/s per core), {self.wall_s:.1f} s in all; "
            f"results in {self.out}"
        )


def _load_source(path: str | Path) -> tuple[Any, Margins, str]:
    """The robot and margins of a robot or problem file (a problem has ``robot:``)."""
    from hybrid_opt.problem import load_problem, load_robot, load_yaml_file

    data = load_yaml_file(Path(path))
    if "robot" in data or "start" in data:
        try:  # a task file (waypoints) too, where the tree has tasks (issue 10)
            from hybrid_opt.problem import load_task
        except ImportError:
            problem = load_problem(path)
        else:
            problem = load_task(path).segments[0]
        m = problem.margins
        margins = Margins(
            float(m.det_hex_ratio),
            float(m.det_tri_ratio),
            float(m.stroke),
            tuple(float(b) for b in problem.delta_bounds),
        )
        return problem.robot, margins, "problem"
    return load_robot(path), Margins(), "robot"


def run_workspace(
    source: str | Path,
    grid: Sequence[str] | Grid,
    out: str | Path,
    *,
    orientation: str | Sequence[float] = (0.0, 0.0, 0.0),
    delta_mode: str = "scalar",
    n_deltas: int | None = None,
    workers: int | None = None,
    plots: bool = True,
    chunk: int = _CHUNK_POSES,
) -> WorkspaceResult:
    """Map a robot's singularity-free workspace over a pose grid.

    Parameters
    ----------
    source : path
        A robot file (margins: ratios 0.1, stroke 0 mm, Delta in [0, 1]) or a problem file
        (its margins and ``delta_bounds``).
    grid : sequence of str or Grid
        ``axis=lo:hi:n`` strings (:func:`parse_grid`) or a :class:`Grid`.
    out : path
        Output folder: ``workspace.csv``, ``workspace.json``, ``workspace_slices.png``,
        ``workspace_volume.png`` (written at once, staged).
    orientation : str or sequence of float
        Angles (rad) not on the grid.
    delta_mode : {"scalar", "per-freedom"}
        One Delta for z, alpha and beta (``n_deltas`` values, default 21), or one each
        (``n_deltas`` per freedom, default 6: 216 combinations).
    workers : int or None
        Worker processes (default: the cores); 0 evaluates in this process.
    plots : bool
        Write the figures.
    chunk : int
        Poses per task.

    Returns
    -------
    WorkspaceResult

    Raises
    ------
    InputError
        A bad file, grid or option; a grid over :data:`MAX_POSES` poses or
        :data:`MAX_EVALUATIONS` evaluations (with the estimate).
    """
    from hybrid_opt.outputs import write_staged

    t_start = time.perf_counter()
    g = grid if isinstance(grid, Grid) else parse_grid(grid, orientation)
    robot, margins, kind = _load_source(source)
    deltas = _delta_grid(delta_mode, n_deltas, margins.delta_bounds)
    if delta_mode == "scalar":
        diag = np.arange(deltas.shape[0])
    else:
        diag = np.flatnonzero((deltas[:, 0] == deltas[:, 1]) & (deltas[:, 1] == deltas[:, 2]))
    n_workers = (os.cpu_count() or 1) if workers is None else workers
    if isinstance(n_workers, bool) or not 0 <= n_workers <= 512:
        raise InputError(f"--workers: {n_workers!r}: give 0 (this process) to 512")
    n, k = g.size, deltas.shape[0]
    evals = n * k
    cores = max(1, min(n_workers, os.cpu_count() or 1))
    estimate = evals / (_RATE_ESTIMATE * cores)
    if n > MAX_POSES or evals > MAX_EVALUATIONS:
        raise InputError(
            f"--grid: {n:,} poses x {k:,} Deltas = {evals:,} evaluations: over the limit "
            f"({MAX_POSES:,} poses, {MAX_EVALUATIONS:,} evaluations; this one would take about "
            f"{estimate:.0f} s on {cores} core(s) and write about {n * 90 / 1e6:.0f} MB); "
            "coarsen the grid or use fewer --deltas"
        )
    try:
        chunk = max(1, int(chunk))
    except (TypeError, ValueError):
        raise InputError(f"chunk: {chunk!r}: give a positive integer") from None
    ranges = [(lo, min(n, lo + chunk)) for lo in range(0, n, chunk)]
    t0 = time.perf_counter()
    init = (robot, margins, g, deltas, diag)
    if n_workers == 0 or len(ranges) == 1:
        _init_worker(*init)
        parts = [_chunk(lo, hi) for lo, hi in ranges]
        used = 1
    else:
        used = min(n_workers, len(ranges))
        with ProcessPoolExecutor(
            max_workers=used,
            mp_context=get_context("spawn"),
            initializer=_init_worker,
            initargs=init,
        ) as pool:
            parts = list(pool.map(_chunk, *zip(*ranges, strict=True)))
    compute_s = time.perf_counter() - t0
    feasible = np.concatenate([p["feasible"] for p in parts])
    margin_best = np.concatenate([p["margin_best"] for p in parts])
    per_delta = np.sum([p["per_delta"] for p in parts], axis=0)
    cpu_s = float(sum(p["seconds"] for p in parts))
    per_freedom = delta_mode != "scalar"
    header = "x,y,z,alpha,beta,gamma,feasible," + (
        "delta_z_best,delta_alpha_best,delta_beta_best,margin_best,admissible_fraction,"
        "delta_intervals\n"
        if per_freedom
        else "delta_best,margin_best,delta_intervals\n"
    )
    result = WorkspaceResult(
        out=Path(out),
        poses=n,
        deltas=k,
        feasible=int(feasible.sum()),
        evaluations=evals,
        compute_s=compute_s,
        wall_s=0.0,
        cpu_s=cpu_s,
        workers=used,
    )
    meta = {
        "source": str(source),
        "source_kind": kind,
        "robot": robot.name,
        "margins": {
            "det_hex_ratio": margins.det_hex_ratio,
            "det_tri_ratio": margins.det_tri_ratio,
            "stroke_mm": margins.stroke,
            "delta_bounds": list(margins.delta_bounds),
        },
        "grid": {
            a: {"lo": v[0], "hi": v[-1], "n": len(v)} for a, v in zip(AXES, g.axes, strict=True)
        },
        "delta_mode": delta_mode,
        "delta_values": sorted(set(deltas[:, 0].tolist())),
        "delta_intervals_note": (
            "sampled on the Delta grid (step "
            f"{(margins.delta_bounds[1] - margins.delta_bounds[0]) / (diag.size - 1):.4g}); "
            "hybrid-opt check proves intervals at a problem's ends"
        ),
        "poses": n,
        "feasible": result.feasible,
        "feasible_fraction": result.feasible / n,
        "fraction_per_delta": {
            ",".join(f"{v:.6g}" for v in deltas[j]) if per_freedom else f"{deltas[j, 0]:.6g}": (
                int(per_delta[j]) / n
            )
            for j in (diag if per_freedom else range(k))
        },
        "evaluations": evals,
        "compute_s": compute_s,
        "kernel_cpu_s": cpu_s,
        "workers": used,
        "poses_per_s_per_core": result.poses_per_s_per_core,
    }

    def fill(folder: Path) -> None:
        write_atomic(folder / "workspace.csv", "".join([header, *(p["text"] for p in parts)]))
        if plots:
            from hybrid_opt.outputs import plot_workspace

            plot_workspace(folder, g, feasible, margin_best, deltas, per_delta, diag, n)
        write_atomic(folder / "workspace.json", json.dumps(meta, indent=2) + "\n")

    write_staged(out, fill)
    return _replace_wall(result, time.perf_counter() - t_start)


def _replace_wall(result: WorkspaceResult, wall_s: float) -> WorkspaceResult:
    import dataclasses

    return dataclasses.replace(result, wall_s=wall_s)
