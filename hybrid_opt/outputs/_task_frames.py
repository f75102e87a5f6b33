"""A task drawn as one scene: every segment on one timeline, its waypoints and stops marked.

:func:`task_scene` turns a task's profile tables (the rows of its profile CSVs, segment
first) into the :class:`~hybrid_opt.outputs._scene.Scene` the animation and the video draw:
each frame's pose is its segment's timed curve at the row's u, so the drawn legs are the
profile's; the nominal path and the timed trace run through every segment; the waypoints are
marked in the scene (start, each stop, each pass-through waypoint, goal) and each method's
stops on its timeline (``[arrive, leave]`` in s: the rows at rest at the stop, dwell
included).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from hybrid_opt.outputs._scene import (
    DEFAULT_FPS,
    Landmarks,
    MethodFrames,
    Scene,
    frame_indices,
    method_frames,
    nominal_tool_path,
    robot_points,
    timed_path,
)
from hybrid_opt.paths import nominal_of

if TYPE_CHECKING:
    from hybrid_opt.problem import Problem

__all__ = ["task_landmarks", "task_scene", "task_stops"]

#: columns of a task profile table before the legs: segment, t (s), u
_SEGMENT, _T, _U = 0, 1, 2


def task_landmarks(task: Any) -> Landmarks:
    """The nominal tool path through every segment of ``task`` (a
    :class:`~hybrid_opt.problem.Task`) and its waypoints: ``start``, ``stop k`` (a stop
    between segments), ``via`` (a pass-through waypoint) and ``goal``."""
    robot = task.robot
    nominal, labels, marks = [], [], []
    last = len(task.segments) - 1
    for k, seg in enumerate(task.segments):
        nominal.append(nominal_tool_path(seg))
        u = np.array([0.0, *seg.via_u, 1.0])
        names = ["start" if k == 0 else None] + ["via"] * len(seg.via_u)
        names.append("goal" if k == last else f"stop {k + 1}")
        poses = np.asarray(nominal_of(seg).poses(u), dtype=float)
        deltas = np.broadcast_to(np.asarray(seg.delta, dtype=float), (len(u), 3))
        tool = robot_points(robot, poses, deltas).tool
        for name, point in zip(names, tool, strict=True):
            if name is not None:  # a stop is drawn once, as the end of its first segment
                labels.append(name)
                marks.append(point)
    return Landmarks(np.vstack(nominal), "waypoints", tuple(labels), np.vstack(marks))


def task_stops(table: np.ndarray, segments: int) -> list[list[float]]:
    """The stops of one method's task profile on its timeline: ``[arrive, leave]`` (s) of the
    start (its dwell), of each stop between segments and of the goal.

    Parameters
    ----------
    table : np.ndarray, shape (N, C)
        The task's profile rows (``segment, t, u, ...``).
    segments : int

    Returns
    -------
    list of [float, float]
        ``segments + 1`` pairs: the first and last row at rest at each stop (the start at
        u = 0 of segment 0, stop k at u = 1 of segment k - 1).
    """
    seg = table[:, _SEGMENT]
    t = table[:, _T]
    u = table[:, _U]
    out = []
    at_start = (seg == 0) & (u == 0.0)
    out.append([float(t[at_start].min()), float(t[at_start].max())])
    for k in range(segments):
        rest = (seg == k) & (u == 1.0)
        out.append([float(t[rest].min()), float(t[rest].max())])
    return out


def _frames(
    task: Any, outcome: Any, method: str, table: np.ndarray, fps: float, problem: Problem
) -> MethodFrames:
    """One method's frames along the whole task: each frame's pose on its segment's curve."""
    robot = task.robot
    idx = frame_indices(table[:, _T], fps)
    seg = table[idx, _SEGMENT].astype(int)
    u = np.clip(table[idx, _U], 0.0, 1.0)
    poses = np.empty((len(idx), 6))
    deltas = np.empty((len(idx), 3))
    dense = np.linspace(0.0, 1.0, 301)
    traces = []
    for k, segment in enumerate(task.segments):
        run = outcome.segments[k].runs[method]
        path = timed_path(segment, run.result.path, run.timing.path)
        traces.append(robot_points(robot, *path.curve(dense)).tool)
        here = seg == k
        if here.any():
            p, d = path.curve(u[here])
            poses[here] = p
            deltas[here] = np.broadcast_to(np.asarray(d, dtype=float), (int(here.sum()), 3))
    forces = table[idx, -9:] if task.segments[0].force_limits is not None else None
    return method_frames(
        problem,
        method,
        table[idx, _T],
        u,
        poses,
        deltas,
        np.vstack(traces),
        float(table[-1, _T]),
        forces,
    )


def task_scene(outcome: Any, profiles: dict[str, np.ndarray | None], fps: float = DEFAULT_FPS):
    """The :class:`~hybrid_opt.outputs._scene.Scene` of a task.

    Parameters
    ----------
    outcome : TaskRun
        A task's run (:class:`hybrid_opt.runs.TaskRun`).
    profiles : dict
        method -> the task's profile table (the rows of its profile CSV, segment first), or
        None where the method has no profile (not certified, or a segment not timed).
    fps : float
        Frames per second drawn from each profile (s^-1).

    Returns
    -------
    Scene
        Named after the task, drawn against its first segment's margins and limits (the
        segments share the robot, its limits and the margins).
    """
    task = outcome.task
    problem = task.segments[0].replace(name=task.name)
    frames: dict[str, MethodFrames] = {}
    skipped: dict[str, str] = {}
    stops: dict[str, list[list[float]]] = {}
    for method in outcome.methods:
        table = profiles.get(method)
        if table is None:
            summary = outcome.summary(method)
            skipped[method] = (
                "not timed" if summary["certified"] else f"not certified ({summary['status']})"
            )
            continue
        frames[method] = _frames(task, outcome, method, table, fps, problem)
        stops[method] = task_stops(table, len(task.segments))
    landmarks = task_landmarks(task)
    landmarks = Landmarks(
        landmarks.nominal, landmarks.name, landmarks.labels, landmarks.points, stops
    )
    return Scene(problem, frames, skipped, landmarks)
