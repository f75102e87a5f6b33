"""The pipeline of a task: every segment planned, certified and timed, one motion written.

Each segment goes through :func:`hybrid_opt.runs.run` (segments are independent at
their stops). A method's task result is certified only if every segment's is; its reason
names the first segment that is not (and the u within it, from the segment's reason). The
profile is the segments' profiles (each at rest at its stops, moving through pass-through
waypoints) with the dwell at each stop held between them, on one control clock: every row
at ``t = k / rate_hz``. The stops land on the clock: the robot rests until the next tick
(less than one period, so every limit holds and no segment is re-timed), and a dwell is
held for whole periods (rounded up).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hybrid_opt._runtime.atomic import write_atomic
from hybrid_opt.outputs import (
    FORCE_COLUMNS,
    JERK_COLUMNS,
    PROFILE_COLUMNS,
    csv_text,
    is_plan_file,
    merge_joint_figures,
    path_columns,
    path_file_name,
    path_table,
    profile_file_name,
    write_staged,
    write_summary,
)
from hybrid_opt.planners import methods_for
from hybrid_opt.problem import Task
from hybrid_opt.results import RunResult
from hybrid_opt.runs._pipeline import NO_VIEWS, run

__all__ = [
    "TaskRun",
    "run_task",
    "task_profile",
    "write_task",
    "write_task_video",
    "written_profiles",
]

#: how far (in control periods) a time may be from a tick and still be on it
CLOCK_TOL = 1e-6


@dataclass(frozen=True)
class TaskRun:
    """The outcome of :func:`run_task`: each segment's :class:`RunResult`, in order."""

    task: Task
    segments: tuple[RunResult, ...]
    methods: tuple[str, ...]

    def summary(self, method: str) -> dict[str, Any]:
        """``summary.json``'s ``results[method]``: the task totals and ``segments``."""
        parts = [seg.runs[method].summary() for seg in self.segments]
        bad = next((k for k, p in enumerate(parts) if not p["certified"]), None)
        jump = self.stop_jump(method)
        if bad is None and jump is None:
            status, reason = "certified", ""
        elif bad is None:
            k, mm = jump
            status = "not_certified"
            reason = (
                f"the legs jump {mm:.4g} mm at the stop between {self.task.segment_label(k)} "
                "and the next (the two segments' Delta differ there)"
            )
        else:
            status = parts[bad]["status"]
            reason = f"{self.task.segment_label(bad)}: {parts[bad]['reason']}"
        durations = [p.get("duration_s") for p in parts]
        rate = self.task.segments[0].timing.rate_hz
        dwell_ticks = sum(_clock_ticks(d, rate) for d in self.task.dwells)
        timed = all(d is not None for d in durations)
        certs = [p["certificate"] for p in parts]
        lbs = [c["min_lower_bound"] for c in certs]

        def lowest(key):
            vals = [lb.get(key) for lb in lbs]
            return None if any(v is None for v in vals) else min(vals)

        def largest(key):
            vals = [p.get(key) for p in parts]
            return None if any(v is None for v in vals) else max(vals)

        forced = "max_force_ratio" in parts[0]  # the segments share the robot and its limits
        bound_keys = ("stroke", "det_hex_ratio", "det_tri_ratio", "offset")
        forces = {}
        if forced:
            bound_keys += ("force",)
            forces = {
                "max_force_ratio": largest("max_force_ratio"),
                "max_force": np.max([p["max_force"] for p in parts], axis=0).tolist(),
            }
            if all("max_dynamic_force_ratio" in p for p in parts):
                forces["max_dynamic_force_ratio"] = largest("max_dynamic_force_ratio")
        # the joint and clearance figures (where the robot has their data) and their bounds
        forces.update(merge_joint_figures(parts))
        bound_keys += tuple(k for k in ("joint_angle", "clearance") if k in lbs[0])

        # the reference durations (s): the segments' own, summed, plus the dwells as held;
        # each only where every segment has it (as the comparison table reads them)
        reference: dict[str, Any] = {}
        for key in ("duration_jerk_free_s", "duration_naive_s", "duration_lower_bound_s"):
            if all(p.get(key) is not None for p in parts):
                reference[key] = sum(p[key] for p in parts) + dwell_ticks / rate
        objectives = {p.get("objective") for p in parts}
        if len(objectives) == 1 and None not in objectives:
            reference["objective"] = objectives.pop()

        return {
            "status": status,
            "certified": status == "certified",
            "reason": reason,
            "min_stroke_margin": min(p["min_stroke_margin"] for p in parts),
            "min_det_hex_ratio": min(p["min_det_hex_ratio"] for p in parts),
            "min_det_tri_ratio": min(p["min_det_tri_ratio"] for p in parts),
            "max_offset": max(p["max_offset"] for p in parts),
            "max_delta_step": max(p["max_delta_step"] for p in parts),
            "max_leg_step": np.max([p["max_leg_step"] for p in parts], axis=0).tolist(),
            "solve_time_s": sum(p["solve_time_s"] for p in parts),
            # on the control clock, as the profile runs: each segment to the tick its stop
            # lands on, each dwell in whole periods (rounded up)
            "duration_s": (
                (sum(_clock_ticks(d, rate) for d in durations) + dwell_ticks) / rate
                if timed
                else None
            ),
            "dwell_s": dwell_ticks / rate,
            **reference,
            **forces,
            "delta_mode": (
                "per_freedom" if any(p["delta_mode"] == "per_freedom" for p in parts) else "scalar"
            ),
            "certificate": {
                "method": "interval_mean_value",
                "proven": all(c["proven"] for c in certs),
                "intervals": sum(c["intervals"] for c in certs),
                "bisections": sum(c["bisections"] for c in certs),
                "time_s": sum(c["time_s"] for c in certs),
                "min_lower_bound": {k: lowest(k) for k in bound_keys},
            },
            "segments": parts,
        }

    def stop_jump(self, method: str, tol_mm: float = 1e-6) -> tuple[int, float] | None:
        """The first stop where the legs of segment k's end and segment k + 1's start differ
        by more than ``tol_mm`` (the segment and the jump, mm), or None: a certified task
        must not need a step of the actuators at a stop."""
        for k in range(len(self.segments) - 1):
            a = self.segments[k].runs[method].result.path
            b = self.segments[k + 1].runs[method].result.path
            robot = self.task.robot
            la = robot.leg_lengths(a.poses[-1:], a.deltas[-1:])[0]
            lb = robot.leg_lengths(b.poses[:1], b.deltas[:1])[0]
            jump = float(np.max(np.abs(la - lb)))
            if jump > tol_mm:
                return k, jump
        return None

    def certified(self, method: str) -> bool:
        return self.summary(method)["certified"]

    def summaries(self) -> dict[str, dict[str, Any]]:
        return {m: self.summary(m) for m in self.methods}


def run_task(
    task: Task,
    methods: str | Iterable[str] = "all",
    *,
    timing: bool = True,
    out: str | Path | None = None,
    plots: bool = True,
) -> TaskRun:
    """Plan, certify and time every segment of a task with each method; with ``out``, write
    the task's outputs (:func:`write_task`)."""
    names = tuple(methods_for(task.segments[0], methods))
    # per method, segment after segment: each starts with the Delta its predecessor ended
    # with at their shared stop, so the legs do not jump there
    per_method: dict[str, list] = {}
    for name in names:
        prev = None
        runs = per_method[name] = []
        for seg in task.segments:
            if prev is not None and prev.certified:
                seg = seg.replace(delta_start=tuple(prev.path.deltas[-1]))
            # one segment after another (each needs the one before), all in this process:
            # children would import and build again what this process has
            outcome_k = run(seg, [name], timing=timing, children=False)
            runs.append(outcome_k)
            prev = outcome_k.runs[name].result
    segments = tuple(
        RunResult(task.segments[k], {m: per_method[m][k].runs[m] for m in names})
        for k in range(len(task.segments))
    )
    outcome = TaskRun(task, segments, names)
    if out is not None:
        write_task(outcome, out, plots=plots)
    return outcome


def task_profile(outcome: TaskRun, method: str) -> np.ndarray | None:
    """The task's profile table (rows: ``segment, t, u, l1..l9, v1..v9, a1..a9`` [``,
    j1..j9``] [``, f1..f9``]), every row on the control clock ``t = k / rate_hz``: each
    segment's rows at control periods from its start, its stop landed on the next tick
    (the robot rests there for less than one period: a row at rest with the stop's legs),
    then the dwell at that stop held for whole periods (rounded up), at rest (zero rates,
    the static forces). None when a segment is not timed.

    A pass-through waypoint has no row of its own (it falls between two ticks); the path
    CSV holds it exactly.
    """
    task = outcome.task
    rate = task.segments[0].timing.rate_hz
    profiles = [seg.runs[method].timing.profile for seg in outcome.segments]
    if any(p is None for p in profiles):
        return None
    # after the legs: v, a (18 columns), j (9 more) when a jerk limit is set, then the forces
    # f (9, N) where the robot has force limits: at a stop they are the static ones
    forced = task.segments[0].force_limits is not None
    n_rates = min(p.table().shape[1] for p in profiles) - 11 - (9 if forced else 0)
    rows: list[np.ndarray] = []
    tick = 0  # the task clock, in whole periods

    def at_rest(k: int, u: float, legs: np.ndarray, ticks: np.ndarray) -> np.ndarray:
        """Rows of segment k at rest at u with ``legs``, at the given ticks."""
        rates = np.zeros(n_rates)
        if forced:
            seg = task.segments[k]
            poses, deltas = outcome.segments[k].runs[method].result.path.curve(np.array([u]))
            rates = np.concatenate([rates, seg.robot.leg_forces(poses, deltas, seg.load)[0]])
        n = len(ticks)
        return np.column_stack(
            [
                np.full(n, k),
                ticks / rate,
                np.full(n, u),
                np.repeat(legs[None], n, axis=0),
                np.repeat(rates[None], n, axis=0),
            ]
        )

    def hold(legs: np.ndarray, u: float, k: int, dwell: float) -> None:
        nonlocal tick
        n = _clock_ticks(dwell, rate)
        if n:
            rows.append(at_rest(k, u, legs, tick + np.arange(1, n + 1)))
            tick += n

    for k, table in enumerate(p.table() for p in profiles):
        if forced:  # the rates kept (v, a, and j where every segment has them), then f
            table = np.column_stack([table[:, : 11 + n_rates], table[:, -9:]])
        else:
            table = table[:, : 11 + n_rates]
        if k == 0:
            rows.append(at_rest(0, 0.0, table[0, 2:11], np.array([0])))
            hold(table[0, 2:11], 0.0, 0, task.dwells[0])
        periods = table[:, 0] * rate
        near = np.rint(periods)
        end = _clock_ticks(float(table[-1, 0]), rate)
        # the segment's rows at its control periods; its first repeats the stop held before
        keep = np.abs(periods - near) <= CLOCK_TOL
        keep[0] = keep[-1] = False
        keep &= near < end  # the tick of the stop is the stop's row
        body = table[keep].copy()
        body[:, 0] = (tick + near[keep]) / rate
        rows.append(np.column_stack([np.full(len(body), k), body]))
        if abs(periods[-1] - end) <= CLOCK_TOL:  # the segment ends on a tick: its own row
            last = table[-1:].copy()
            last[0, 0] = (tick + end) / rate
            rows.append(np.column_stack([[k], last]))
        else:  # the stop lands on the next tick: at rest there
            rows.append(at_rest(k, 1.0, table[-1, 2:11], np.array([tick + end])))
        tick += end
        hold(table[-1, 2:11], 1.0, k, task.dwells[k + 1])
    return np.vstack(rows)


def written_profiles(
    outcome: TaskRun, summaries: dict[str, dict] | None = None
) -> dict[str, np.ndarray | None]:
    """Each method's task profile table as its profile CSV holds it (:func:`task_profile`),
    None where none is written: a method whose task is not certified, or a segment not timed."""
    summaries = outcome.summaries() if summaries is None else summaries
    return {
        m: task_profile(outcome, m) if summaries[m]["certified"] else None for m in outcome.methods
    }


def write_task_video(outcome: TaskRun, out: str | Path, *, method: str = "optimal"):
    """``solve --video`` of a task: ``animation.mp4`` (or ``.gif``) of one method along the
    whole task, its stops in the title (:func:`hybrid_opt.outputs.write_video`); returns
    its (path or None, one line)."""
    from hybrid_opt.outputs import VIDEO_FPS, task_scene, write_video

    scene = task_scene(outcome, written_profiles(outcome), VIDEO_FPS)
    return write_video(scene, out, method=method)


def _clock_ticks(duration: float, rate_hz: float) -> int:
    """The whole control periods that hold ``duration`` (s) at ``rate_hz``: rounded up, a
    duration within :data:`CLOCK_TOL` periods of a tick taken as that tick."""
    return int(np.ceil(duration * rate_hz - CLOCK_TOL))


def write_task(outcome: TaskRun, out: str | Path, *, plots: bool = True) -> Path:
    """Write a task's files (staged and switched in at once, as for a problem):
    ``summary.json``, each method's path with a ``segment`` column first
    (``<method>_path.csv``, or ``<method>_path_uncertified.csv`` when the task is not
    certified for it) and, for a certified method whose every segment is timed,
    ``<method>_profile.csv``, and (``plots``) the figures of the whole task. A method's
    profile is never written when the task is not certified for it (a segment, or a jump
    of the legs at a stop); ``summary.json`` records each method's ``path_file`` and
    ``profile_file`` (None when none) and ``views`` (with ``plots``: ``animation.html``, every
    segment on one timeline, and ``report.html``)."""

    def fill(directory: Path) -> None:
        task = outcome.task
        summaries = outcome.summaries()
        profiles = written_profiles(outcome, summaries)
        for m in outcome.methods:
            certified = summaries[m]["certified"]
            tables = []
            for k, seg in enumerate(outcome.segments):
                table = path_table(task.segments[k], seg.runs[m].result.path)
                tables.append(np.column_stack([np.full(len(table), k), table]))
            write_atomic(
                directory / path_file_name(m, certified),
                csv_text(["segment", *path_columns(task.segments[0])], np.vstack(tables)),
            )
            prof = profiles[m]
            summaries[m]["path_file"] = path_file_name(m, certified)
            summaries[m]["profile_file"] = None if prof is None else profile_file_name(m)
            if prof is not None:
                forces = task.segments[0].force_limits is not None
                extra = prof.shape[1] - 1 - len(PROFILE_COLUMNS) - (9 if forces else 0)
                columns = PROFILE_COLUMNS + (JERK_COLUMNS if extra == 9 else [])
                columns = columns + (FORCE_COLUMNS if forces else [])
                write_atomic(
                    directory / profile_file_name(m), csv_text(["segment", *columns], prof)
                )
        views = dict(NO_VIEWS)
        if plots:
            from hybrid_opt.outputs import plot_task, write_task_views

            plot_task(directory, outcome, profiles)
            views = write_task_views(directory, outcome, profiles, summaries)
        write_summary(directory, task.name, summaries, views=views)

    return write_staged(out, fill, replaces=is_plan_file)
