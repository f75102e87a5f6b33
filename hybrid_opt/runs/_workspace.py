"""Workspace maps: which poses of a grid are singularity-free, for which split factor.

``hybrid-opt workspace ROBOT_OR_PROBLEM --grid x=lo:hi:n ...`` evaluates every grid pose
at every value of a Delta grid with the vectorised numeric model
(:meth:`hybrid_opt.kinematics.Robot.evaluate`), proves the verdict of every pose no grid
value admits, in chunks of poses spread over worker processes, and writes ``workspace.csv``
(one row per pose), ``workspace.json`` (the grid, the margins, the reachable fraction per
Delta, the verdict counts, the timings) and two figures.

The condition is :func:`hybrid_opt.certify.check_poses`'s: every leg within
``[l_min + stroke, l_max - stroke]``, ``det_hex_ratio >= margins.det_hex_ratio``,
``det_tri_ratio >= margins.det_tri_ratio``, both ratios positive. Margins come from a
problem file, or for a robot file are a problem's defaults (both ratios 0.1, stroke 0 mm,
Delta in [0, 1]). The *normalised margin* of a pose at a Delta is the smallest of the leg
distances to their limits (less the stroke margin) divided by half the stroke range, and
of ``det_hex_ratio - eps_hex`` and ``det_tri_ratio - eps_tri`` (as
:meth:`hybrid_opt.certify.PoseCheck.worst`); it is >= 0 where the pose is admissible.

The robot's optional data add their parts, each only where given (and then in
``workspace.json``'s margins): with ``actuators.f_max`` every static leg force within its
cap (``force_caps_n``, N; margin ``1 - |f_k| / cap_k``); with joint limits every joint's
tilt within its limit (``joint_limits_deg``, the order of
:data:`hybrid_opt.kinematics.JOINT_NAMES`; margin ``1 - theta_k / limit_k``); with
``legs.diameter`` every leg pair's axis distance less the diameter at least the problem's
``margins.clearance`` (0 mm for a robot file; ``leg_diameter_mm``, ``clearance_mm`` and
their sum ``clearance_min_mm``, the least axis distance; margin ``(gap - clearance) /
diameter``). Without them the map is the plain condition's.

**Verdicts are proven** (:mod:`hybrid_opt.runs._workspace_proof`): ``feasible`` is the
sampled answer (some grid Delta admissible), ``verdict`` the proven one. A pose admissible at
a grid Delta is ``feasible`` with that value as its witness; every other pose goes through an
interval branch and bound over Delta (all of a chunk's such poses in one numpy batch per
level, the same condition with its force, joint and clearance rows): ``infeasible`` when every
Delta in ``delta_bounds`` is proven inadmissible, ``feasible`` when a box of Deltas is proven
admissible (the witness inside it: a window narrower than the grid step), ``undecided`` when
its box budget runs out. ``delta_intervals`` are proven too: every Delta of a listed interval
is admissible (each run of admissible scalar grid values proven as one interval, or the
windows found between grid values); a true interval may reach up to a grid step further.

Limits (:data:`MAX_POSES`, :data:`MAX_EVALUATIONS`) are checked before any work, and a
refusal states the estimate.
"""

from __future__ import annotations

import importlib
import json
import os
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from functools import partial
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

from hybrid_opt._runtime import forked
from hybrid_opt._runtime.atomic import write_atomic
from hybrid_opt.errors import InputError, WorkersError
from hybrid_opt.kinematics import COMPILED_MIN
from hybrid_opt.runs._workspace_eval import _chunk, _init_worker
from hybrid_opt.runs._workspace_grid import AXES, Grid, Margins, _delta_grid, parse_grid
from hybrid_opt.runs._workspace_kernel import prepare_kernels
from hybrid_opt.runs._workspace_proof import INTERVAL_BOXES, VERDICT_SEARCH, VERDICTS

__all__ = ["MAX_EVALUATIONS", "MAX_POSES", "WorkspaceResult", "run_workspace"]

#: most grid poses (rows of workspace.csv, about 90 bytes each)
MAX_POSES = 2_000_000
#: most (pose, Delta) evaluations: about 25-40 s on this 2-core machine
MAX_EVALUATIONS = 60_000_000
#: evaluations per second per core assumed by a refusal's estimate (measured 0.9-1.2 M)
_RATE_ESTIMATE = 1.0e6
#: poses per chunk: the proofs' cost per level is partly fixed, so larger chunks pay it less
#: often (the 10^6-pose map's compute 4.50-4.54 s against 4.69-4.79 at 8,192 and 4.72 at
#: 16,384, 4.87 at 49,152); with 21 Deltas a chunk's arrays stay under glibc's 32 MB heap
#: threshold
_CHUNK_POSES = 24_576
#: and (pose, Delta) evaluations per chunk at most: a per-freedom map's 216 Deltas a pose
#: make chunks of 9,259 poses (a chunk's evaluation peaks at about 270 MB, measured with
#: tracemalloc; 8,192 poses a chunk peaked at about 160 MB)
_CHUNK_EVALUATIONS = 2_000_000
#: the least chunk a map is cut into to give every worker work (poses)
_MIN_SPLIT = 1024
#: what the figures import, imported while the workers compute
PLOT_IMPORTS = (
    "matplotlib.figure",
    "matplotlib.backends.backend_agg",
    "hybrid_opt.outputs._workspace_figures",
)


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
    proven_feasible : int
        Poses of verdict ``feasible``: those of the grid and those whose window between
        grid values the proof found.
    undecided : int
        Poses of verdict ``undecided`` (neither feasible nor proven infeasible).
    evaluations : int
        ``poses * deltas``.
    compute_s : float
        Wall time of the evaluation (workers' start included), s.
    wall_s : float
        The whole command, files and figures included, s.
    cpu_s : float
        CPU time the workers spent in the kernel (evaluation and formatting), s.
    workers : int
        Worker processes used (1: this process).
    requested : int or None
        Workers asked for, where that differs from ``workers`` (a map of one chunk is
        computed in this process: a pool would only add its start-up).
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
    requested: int | None = None
    proven_feasible: int = 0
    undecided: int = 0

    @property
    def poses_per_s_per_core(self) -> float:
        """Grid poses (each at every Delta) per CPU second of the kernel on one core."""
        return self.poses / self.cpu_s if self.cpu_s > 0 else float("inf")

    def line(self) -> str:
        """One line for the terminal."""
        return (
            f"workspace: {self.poses} poses x {self.deltas} Deltas = {self.evaluations} "
            f"evaluations; {self.proven_feasible} feasible ({self.proven_feasible / self.poses:.1%}"
            f"; {self.proven_feasible - self.feasible} of them between grid Deltas), "
            f"{self.poses - self.proven_feasible - self.undecided} proven infeasible, "
            f"{self.undecided} undecided; "
            f"{self.compute_s:.1f} s on {self.workers} worker(s){self._why_fewer()} "
            f"({self.poses_per_s_per_core:,.0f} poses/s per core), {self.wall_s:.1f} s in all; "
            f"results in {self.out}"
        )

    def _why_fewer(self) -> str:
        if self.requested is None or self.requested == self.workers:
            return ""
        if self.workers == 1 and self.requested > 1:
            return f" (of {self.requested} asked for: the map is one chunk, computed here)"
        return f" (of {self.requested} asked for: one per chunk of the map)"


def _load_source(path: str | Path) -> tuple[Any, Margins, str]:
    """The robot and margins of a robot or problem file (a problem has ``robot:``)."""
    from hybrid_opt.problem import load_problem, load_robot, load_yaml_file

    data = load_yaml_file(Path(path))
    if "robot" in data or "start" in data:
        try:  # a task file (waypoints) too, where the tree has tasks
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
            *_force_condition(problem.force_limits, problem.load),
            **_joint_condition(problem.robot, float(m.clearance)),
        )
        return problem.robot, margins, "problem"
    robot = load_robot(path)
    joints = _joint_condition(robot, 0.0)  # a problem's default clearance margin, 0 mm
    if robot.f_max is None:
        return robot, Margins(**joints), "robot"
    from hybrid_opt.kinematics import Load

    return (
        robot,
        Margins(force_caps=tuple(robot.f_max), load=Load(robot.bodies), **joints),
        "robot",
    )


def _force_condition(caps, load) -> tuple:
    """``(force_caps, load)`` of :class:`Margins`: none without force limits."""
    return (None, None) if caps is None else (tuple(float(c) for c in caps), load)


def _joint_condition(robot, clearance: float) -> dict[str, Any]:
    """The joint and clearance fields of :class:`Margins`: the robot's tilt limits (rad), its
    leg diameter (mm) and the clearance margin (mm); none where the robot has no such data."""
    out: dict[str, Any] = {}
    if robot.joint_max_angle is not None:
        out["joint_limits"] = tuple(float(a) for a in robot.joint_max_angle)
    if robot.leg_diameter is not None:
        out.update(leg_diameter=float(robot.leg_diameter), clearance=clearance)
    return out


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
    chunk: int | None = None,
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
    chunk : int, optional
        Poses per task (default :data:`_CHUNK_POSES`, fewer where the Deltas are many:
        :data:`_CHUNK_EVALUATIONS` evaluations at most).

    Returns
    -------
    WorkspaceResult

    Raises
    ------
    InputError
        A bad file, grid or option; a grid over :data:`MAX_POSES` poses or
        :data:`MAX_EVALUATIONS` evaluations (with the estimate).
    WorkersError
        A worker process ended before the map was computed (nothing is written).
    """
    from hybrid_opt.outputs import column_units, write_staged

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
    if chunk is None:
        chunk = max(1, min(_CHUNK_POSES, _CHUNK_EVALUATIONS // k))
    try:
        chunk = max(1, int(chunk))
    except (TypeError, ValueError):
        raise InputError(f"chunk: {chunk!r}: give a positive integer") from None
    if n_workers > 1:  # a chunk per worker at least (the proofs' share varies by region)
        chunk = min(chunk, max(_MIN_SPLIT, -(-n // n_workers)))
    ranges = [(lo, min(n, lo + chunk)) for lo in range(0, n, chunk)]
    t0 = time.perf_counter()
    init = (robot, margins, g, deltas, diag)
    if n_workers == 0 or len(ranges) == 1:
        _init_worker(*init)  # this process: its malloc left as it is
        parts = [_chunk(lo, hi) for lo, hi in ranges]
        used = 1
    else:
        used = min(n_workers, len(ranges))
        if chunk * len(deltas) >= COMPILED_MIN:
            prepare_kernels(robot, margins, per_freedom=delta_mode != "scalar")
        forked.resource_tracker_without_sighup()
        try:
            with ProcessPoolExecutor(
                max_workers=used,
                mp_context=get_context("spawn"),
                initializer=forked.pool_initializer,  # the workers die with this process
                initargs=(os.getpid(), partial(_init_worker, pool=True), *init),
            ) as pool:
                pending = pool.map(_chunk, *zip(*ranges, strict=True))  # every chunk submitted
                if plots:  # the figures' imports (0.35 s) while the workers compute
                    _import_all(PLOT_IMPORTS)
                parts = list(pending)
        except BrokenProcessPool as exc:
            raise WorkersError(
                f"workspace: a worker process ended before the map was computed (nothing "
                f"written): it was killed (out of memory?) or could not start; a script that "
                f'calls run_workspace must call it under `if __name__ == "__main__":` (each '
                f"of the {used} workers starts by importing the main module), or pass workers=0"
            ) from exc
    compute_s = time.perf_counter() - t0
    feasible = np.concatenate([p["feasible"] for p in parts])
    margin_best = np.concatenate([p["margin_best"] for p in parts])
    per_delta = np.sum([p["per_delta"] for p in parts], axis=0)
    cpu_s = float(sum(p["seconds"] for p in parts))
    per_freedom = delta_mode != "scalar"
    verdict = np.concatenate([p["verdict"] for p in parts])
    counts = {w: int(np.sum(verdict == c)) for c, w in VERDICTS.items()}
    header = "x,y,z,alpha,beta,gamma,feasible,verdict," + (
        "delta_z_best,delta_alpha_best,delta_beta_best,margin_best,admissible_fraction,"
        "delta_z_witness,delta_alpha_witness,delta_beta_witness,delta_intervals\n"
        if per_freedom
        else "delta_best,margin_best,delta_witness,delta_intervals\n"
    )
    result = WorkspaceResult(
        out=Path(out),
        poses=n,
        deltas=k,
        feasible=int(feasible.sum()),
        proven_feasible=counts["feasible"],
        undecided=counts["undecided"],
        evaluations=evals,
        compute_s=compute_s,
        wall_s=0.0,
        cpu_s=cpu_s,
        workers=used,
        requested=None if workers is None or n_workers == 0 else n_workers,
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
            **({} if margins.force_caps is None else {"force_caps_n": list(margins.force_caps)}),
            **_joint_meta(margins),
        },
        "grid": {
            a: {"lo": v[0], "hi": v[-1], "n": len(v)} for a, v in zip(AXES, g.axes, strict=True)
        },
        "delta_mode": delta_mode,
        "delta_values": sorted(set(deltas[:, 0].tolist())),
        "delta_intervals_note": (
            "proven: every Delta of a listed interval is admissible; for a pose admissible "
            "on the Delta grid (step "
            f"{(margins.delta_bounds[1] - margins.delta_bounds[0]) / (diag.size - 1):.4g}) "
            "each run of admissible scalar grid values proven as one interval (a true "
            "interval may reach up to a step further); for a pose feasible only between grid "
            "values, the windows the proof found"
        ),
        "poses": n,
        "feasible": result.feasible,
        "feasible_fraction": result.feasible / n,
        "verdicts": counts,
        "verdict_note": (
            "feasible: admissible at the witness Delta (a grid value, or one proven inside a "
            "window between grid values); infeasible: proven for every Delta in delta_bounds "
            "by interval branch and bound; undecided: the proof's box budget ran out "
            f"({VERDICT_SEARCH[per_freedom][1]} boxes per pose)"
        ),
        "proof_boxes": int(sum(p["boxes"] for p in parts)),
        "proof_boxes_per_pose": {
            "verdict": VERDICT_SEARCH[per_freedom][1],
            "intervals": INTERVAL_BOXES,
        },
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
        "columns": column_units({"workspace.csv": header.strip().split(",")}),
    }

    def fill(folder: Path) -> None:
        def table() -> None:
            write_atomic(folder / "workspace.csv", [header, *(p["text"] for p in parts)])

        if not plots:
            table()
        else:  # the table is written while a forked child draws the slices
            from hybrid_opt.outputs import plot_workspace

            title = (
                f"{robot.name} ({Path(str(source)).name}): {counts['feasible']} of {n} poses "
                f"singularity-free for some Delta, {counts['undecided']} undecided"
            )
            plot_workspace(
                folder,
                g,
                feasible,
                margin_best,
                deltas,
                per_delta,
                diag,
                n,
                title=title,
                verdict=verdict,
                meanwhile=table,
            )
        write_atomic(folder / "workspace.json", json.dumps(meta, indent=2) + "\n")

    write_staged(out, fill)
    return _replace_wall(result, time.perf_counter() - t_start)


def _import_all(modules: Sequence[str]) -> None:
    for name in modules:
        try:
            importlib.import_module(name)
        except ImportError:  # the figures import it again and say why
            pass


def _joint_meta(margins: Margins) -> dict[str, Any]:
    """The json's joint limits (deg) and clearance (mm) entries, each only where given."""
    out: dict[str, Any] = {}
    if margins.joint_limits is not None:
        out["joint_limits_deg"] = np.rad2deg(margins.joint_limits).tolist()
    if margins.leg_diameter is not None:
        out.update(
            leg_diameter_mm=margins.leg_diameter,
            clearance_mm=margins.clearance,
            clearance_min_mm=margins.clearance_min,
        )
    return out


def _replace_wall(result: WorkspaceResult, wall_s: float) -> WorkspaceResult:
    import dataclasses

    return dataclasses.replace(result, wall_s=wall_s)
