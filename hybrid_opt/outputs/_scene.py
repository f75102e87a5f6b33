"""The robot's drawn geometry along a timed path: joint positions per frame (numpy only).

Everything here is in the base frame, mm (docs/model.md): hexapod leg i joins base joint ``b_i``
to ``p_A + R_A a_i``; tripod leg j joins ``p_A + R_A c_j`` to ``p_A + R_A T_AE e_j``, with
``T_AE = Trans(0, 0, h_tri + z_T) Rx(alpha_T) Ry(beta_T)``. The split of a pose between
hexapod and tripod is the model's own (:meth:`hybrid_opt.kinematics.Robot.split`), so the drawn
legs have the lengths the planner certified. Where the robot has a leg diameter, each leg is
drawn as a cylinder of that diameter about its axis (:func:`cylinder_mesh`) and each frame's
closest two legs are marked by the segment between their axes' closest points
(:func:`closest_points`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from hybrid_opt.kinematics import (
    NUMPY_OPS,
    PAIRS,
    as_deltas,
    mat_array,
    matmul,
    pair_distances_batch,
    rot_x,
    rot_y,
)
from hybrid_opt.paths import nominal_of

if TYPE_CHECKING:
    from hybrid_opt.kinematics import Robot
    from hybrid_opt.paths import PlannedPath
    from hybrid_opt.problem import Problem
    from hybrid_opt.results import RunResult

__all__ = [
    "CYLINDER_SIDES",
    "DEFAULT_FPS",
    "MAX_FRAMES",
    "Landmarks",
    "MethodFrames",
    "RobotPoints",
    "Scene",
    "animated_methods",
    "closest_points",
    "cylinder_faces",
    "cylinder_mesh",
    "frame_indices",
    "leg_axes",
    "method_frames",
    "nominal_tool_path",
    "problem_landmarks",
    "robot_points",
    "run_scene",
    "timed_path",
]

#: frames per second of the animation and the video (the profile is decimated to it); 25 fps
#: keeps the paper's example near 0.3 MB of frame data beside plotly.js's 4.8 MB
DEFAULT_FPS = 25.0
#: at most this many frames per method (a long profile is decimated further)
MAX_FRAMES = 3000
#: the sides of the polygon each leg's cylinder is drawn with
CYLINDER_SIDES = 12


@dataclass(frozen=True)
class RobotPoints:
    """The robot's joints at N poses, base frame, mm.

    Attributes
    ----------
    base : np.ndarray, shape (6, 3)
        Hexapod base joints ``b_i`` (fixed).
    top : np.ndarray, shape (N, 6, 3)
        Hexapod platform joints on A.
    lower, upper : np.ndarray, shape (N, 3, 3)
        Tripod joints on A and on E.
    centre_a, centre_e, tool : np.ndarray, shape (N, 3)
        Centres of platforms A and E, and the end-effector point.
    legs : np.ndarray, shape (N, 9)
        Leg lengths of the drawn segments, mm (1-6 hexapod, 7-9 tripod).
    """

    base: np.ndarray
    top: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    centre_a: np.ndarray
    centre_e: np.ndarray
    tool: np.ndarray
    legs: np.ndarray


def robot_points(robot: Robot, poses: np.ndarray, deltas: np.ndarray) -> RobotPoints:
    """Joint positions of the robot at end-effector poses (mm, rad) and split factors.

    Parameters
    ----------
    robot : Robot
    poses : np.ndarray, shape (N, 6)
        End-effector poses relative to home, mm and rad.
    deltas : np.ndarray, shape (N, 3) or scalar
        Split factor (z, alpha, beta).

    Returns
    -------
    RobotPoints
    """
    geo = robot.geometry
    sp = robot.split(poses, deltas)
    p_a, r_a, q = sp["p_a"], sp["r_a"], sp["q_tri"]
    n = p_a.shape[0]
    r_ae = mat_array(matmul(rot_x(NUMPY_OPS, q[:, 1]), rot_y(NUMPY_OPS, q[:, 2])), n)
    p_ae = np.zeros((n, 3))
    p_ae[:, 2] = geo.h_tri + q[:, 0]

    def in_base(local: np.ndarray) -> np.ndarray:  # (N, k, 3) in A -> base
        return p_a[:, None, :] + np.einsum("nij,nkj->nki", r_a, local)

    base = np.asarray(geo.base_joints, dtype=float)
    top = in_base(np.broadcast_to(np.asarray(geo.platform_joints, float), (n, 6, 3)))
    lower = in_base(np.broadcast_to(np.asarray(geo.lower_joints, float), (n, 3, 3)))
    e_in_a = p_ae[:, None, :] + np.einsum("nij,kj->nki", r_ae, np.asarray(geo.upper_joints, float))
    upper = in_base(e_in_a)
    tool_in_a = p_ae + np.einsum("nij,j->ni", r_ae, np.asarray(geo.tool_offset, float))
    centre_e = in_base(p_ae[:, None, :])[:, 0]
    tool = in_base(tool_in_a[:, None, :])[:, 0]
    legs = np.concatenate(
        [np.linalg.norm(top - base[None], axis=2), np.linalg.norm(upper - lower, axis=2)], axis=1
    )
    return RobotPoints(base, top, lower, upper, p_a, centre_e, tool, legs)


def leg_axes(points: RobotPoints) -> tuple[np.ndarray, np.ndarray]:
    """The nine legs' axes: their joint centres at the start and at the end, each shape
    (N, 9, 3), base frame, mm (hexapod legs from the base joints to A's, tripod legs from
    A's joints to E's)."""
    n = points.top.shape[0]
    starts = np.concatenate([np.broadcast_to(points.base, (n, 6, 3)), points.lower], axis=1)
    ends = np.concatenate([points.top, points.upper], axis=1)
    return starts, ends


def _perpendiculars(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors (..., 3) perpendicular to the unit ``axis`` and to each other (the
    page's script builds the same: z crossed in unless the axis is within 26 deg of z)."""
    helper = np.where(np.abs(axis[..., 2:3]) < 0.9, [0.0, 0.0, 1.0], [1.0, 0.0, 0.0])
    n1 = np.cross(axis, helper)
    n1 = n1 / np.linalg.norm(n1, axis=-1, keepdims=True)
    return n1, np.cross(axis, n1)


def cylinder_mesh(
    starts: np.ndarray, ends: np.ndarray, diameter: float, sides: int = CYLINDER_SIDES
) -> np.ndarray:
    """The vertices of the legs drawn as cylinders of ``diameter`` (mm) about their axes.

    Parameters
    ----------
    starts, ends : np.ndarray, shape (L, 3)
        The L legs' joint centres, mm.
    diameter : float
        mm.
    sides : int
        Vertices of each of a cylinder's two rings.

    Returns
    -------
    np.ndarray, shape (L * 2 * sides, 3)
        Leg after leg: the ring about the start (vertex j at the angle ``2 pi j / sides``),
        then the ring about the end, mm (the faces: :func:`cylinder_faces`).
    """
    starts, ends = np.asarray(starts, dtype=float), np.asarray(ends, dtype=float)
    axis = ends - starts
    axis = axis / np.linalg.norm(axis, axis=1, keepdims=True)
    n1, n2 = _perpendiculars(axis)
    theta = 2.0 * np.pi * np.arange(sides) / sides
    ring = (
        0.5
        * diameter
        * (
            np.cos(theta)[None, :, None] * n1[:, None, :]
            + np.sin(theta)[None, :, None] * n2[:, None, :]
        )
    )
    rings = np.stack([starts[:, None, :] + ring, ends[:, None, :] + ring], axis=1)
    return rings.reshape(-1, 3)


def cylinder_faces(legs: int, sides: int = CYLINDER_SIDES) -> np.ndarray:
    """The triangles (``legs * 2 * sides``, 3) of :func:`cylinder_mesh`'s vertices (their
    indices): two per side of each leg's tube, its ends open."""
    j = np.arange(sides)
    j2 = (j + 1) % sides
    one = np.concatenate(
        [np.column_stack([j, j2, sides + j]), np.column_stack([j2, sides + j2, sides + j])]
    )
    return np.concatenate([one + 2 * sides * leg for leg in range(legs)])


def closest_points(
    p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The closest points of segments ``p0 p1`` and ``q0 q1``, each (N, 3), mm: the points
    of the two segments (not their lines) whose distance is the segments' distance.

    The minimiser of ``|p0 + s u - q0 - t v|^2`` over ``0 <= s, t <= 1``: s of the lines'
    closest points clipped to [0, 1] (0 for parallel segments), t the best for it, and
    where t is clipped, s again the best for that t. Both segments have non-zero length.
    """
    u, v, r = p1 - p0, q1 - q0, p0 - q0
    a = np.einsum("ij,ij->i", u, u)
    e = np.einsum("ij,ij->i", v, v)
    b = np.einsum("ij,ij->i", u, v)
    c = np.einsum("ij,ij->i", u, r)
    f = np.einsum("ij,ij->i", v, r)
    denom = a * e - b * b
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(denom > 1e-12 * a * e, np.clip((b * f - c * e) / denom, 0.0, 1.0), 0.0)
    t = (b * s + f) / e
    s = np.where(t < 0, np.clip(-c / a, 0.0, 1.0), np.where(t > 1, np.clip((b - c) / a, 0, 1), s))
    t = np.clip(t, 0.0, 1.0)
    return p0 + s[:, None] * u, q0 + t[:, None] * v


def timed_path(
    problem: Problem, path: PlannedPath, timed: PlannedPath | None = None
) -> PlannedPath:
    """The curve a profile was timed along: ``timed`` where the run kept it
    (``TimingOutcome.path``), else the path itself, or for the greedy path (linear between
    samples) its refined C2 spline, as :func:`hybrid_opt.runs.timing_path` times it
    (:func:`hybrid_opt.planners.timed_greedy_path`, which depends on the samples only)."""
    if timed is not None:
        return timed
    if path.derivatives is not None:
        return path
    from hybrid_opt.planners import timed_greedy_path

    return timed_greedy_path(problem, path).path


def frame_indices(t: np.ndarray, fps: float = DEFAULT_FPS, max_frames: int = MAX_FRAMES):
    """Rows of a profile (times ``t``, s, increasing) to draw at about ``fps`` frames per
    second: the first row, then the first row at or after each 1 / fps, and the last row.

    Returns
    -------
    np.ndarray of int
    """
    t = np.asarray(t, dtype=float)
    if t.size <= 1:
        return np.arange(t.size)
    duration = float(t[-1] - t[0])
    fps = min(float(fps), max(max_frames - 1, 1) / duration) if duration > 0 else fps
    marks = t[0] + np.arange(0.0, duration, 1.0 / fps)
    idx = np.searchsorted(t, marks - 1e-12)
    idx = np.unique(np.concatenate([idx[idx < t.size], [t.size - 1]]))
    return idx


@dataclass(frozen=True)
class MethodFrames:
    """One timed method, drawn: frame times and the robot at each frame.

    Attributes
    ----------
    method : str
    t, u : np.ndarray, shape (F,)
        Frame times (s) and path parameter.
    points : RobotPoints
        The robot at each frame.
    margins : np.ndarray, shape (F, 9)
        Stroke margin of each leg, mm (distance to the nearer limit; < 0 outside).
    trace : np.ndarray, shape (M, 3)
        The end-effector point along the whole timed path (dense in u), mm.
    duration_s : float
    forces : np.ndarray, shape (F, 9), or None
        Each leg's force under the moving load at the frame times, N (compression
        positive): the profile's rows at those times; None when the problem has no force
        limits or the profile no forces.
    clearances : np.ndarray, shape (F, 18), or None
        Each pair's clearance at the frames (axis distance less the leg diameter, mm; the
        pairs of :data:`~hybrid_opt.kinematics.PAIRS`); None without a leg diameter.
    closest : np.ndarray, shape (F, 2, 3), or None
        The closest points of the axes of each frame's closest pair (the smallest
        clearance), base frame, mm.
    """

    method: str
    t: np.ndarray
    u: np.ndarray
    points: RobotPoints
    margins: np.ndarray
    trace: np.ndarray
    duration_s: float
    forces: np.ndarray | None = None
    clearances: np.ndarray | None = None
    closest: np.ndarray | None = None


def _closest_pairs(points: RobotPoints, clearances: np.ndarray) -> np.ndarray:
    """The closest points (F, 2, 3) of the axes of each frame's closest pair."""
    starts, ends = leg_axes(points)
    pair = np.argmin(clearances, axis=1)
    rows = np.arange(len(pair))
    a = np.array([PAIRS[k][0] - 1 for k in pair], dtype=int)
    b = np.array([PAIRS[k][1] - 1 for k in pair], dtype=int)
    p, q = closest_points(starts[rows, a], ends[rows, a], starts[rows, b], ends[rows, b])
    return np.stack([p, q], axis=1)


def method_frames(
    problem: Problem,
    method: str,
    t: np.ndarray,
    u: np.ndarray,
    poses: np.ndarray,
    deltas: np.ndarray,
    trace: np.ndarray,
    duration_s: float,
    forces: np.ndarray | None = None,
) -> MethodFrames:
    """One method's :class:`MethodFrames` from its frames' times (s), path parameters, poses
    (F, 6; mm, rad) and split factors (F, 3), its tool trace (M, 3; mm), its duration (s) and
    the legs' forces at the frames (F, 9; N) where it has them; the clearances where the
    robot has a leg diameter."""
    robot = problem.robot
    deltas = as_deltas(deltas, len(u), bounded=False)
    pts = robot_points(robot, poses, deltas)
    clearances = closest = None
    if robot.leg_diameter is not None:
        clearances = pair_distances_batch(robot.geometry, poses, deltas) - robot.leg_diameter
        closest = _closest_pairs(pts, clearances)
    return MethodFrames(
        method=method,
        t=np.asarray(t, dtype=float),
        u=np.asarray(u, dtype=float),
        points=pts,
        margins=robot.stroke_margins(pts.legs),
        trace=trace,
        duration_s=float(duration_s),
        forces=forces,
        clearances=clearances,
        closest=closest,
    )


@dataclass(frozen=True)
class Landmarks:
    """What a scene shows beside the robot: the nominal tool path and its marked points.

    Attributes
    ----------
    nominal : np.ndarray, shape (M, 3)
        The end-effector point along the nominal path, base frame, mm.
    name : str
        The marks' legend entry (``start / goal``, or ``waypoints`` for a task).
    labels : tuple of str
        Each mark's text.
    points : np.ndarray, shape (K, 3)
        The marks, base frame, mm.
    stops : dict
        method -> the task's stops on its timeline: ``[arrive_s, leave_s]`` per stop (s);
        empty for a single problem.
    """

    nominal: np.ndarray
    name: str
    labels: tuple[str, ...]
    points: np.ndarray
    stops: dict[str, list[list[float]]] = field(default_factory=dict)


@dataclass(frozen=True)
class Scene:
    """Everything the animation and the video draw of a run or a task.

    Attributes
    ----------
    problem : Problem
        The robot, the margins and the limits drawn against, and the name of the run (for a
        task: its first segment, named after the task).
    frames : dict
        method -> :class:`MethodFrames`, the timed methods in the run's order.
    skipped : dict
        method -> one line saying why it is not animated.
    landmarks : Landmarks
    """

    problem: Problem
    frames: dict[str, MethodFrames]
    skipped: dict[str, str]
    landmarks: Landmarks


def problem_landmarks(problem: Problem) -> Landmarks:
    """A single problem's landmarks: its nominal path, its start and its goal marked."""
    nominal = nominal_tool_path(problem)
    return Landmarks(
        nominal, "start / goal", ("start", "goal"), np.vstack([nominal[0], nominal[-1]])
    )


def run_scene(outcome: RunResult, fps: float = DEFAULT_FPS, methods=None) -> Scene:
    """The :class:`Scene` of a run: its timed methods' frames (:func:`animated_methods`) and
    its problem's landmarks."""
    frames, skipped = animated_methods(outcome, fps, methods)
    return Scene(outcome.problem, frames, skipped, problem_landmarks(outcome.problem))


def animated_methods(
    outcome: RunResult, fps: float = DEFAULT_FPS, methods=None
) -> tuple[dict[str, MethodFrames], dict[str, str]]:
    """Frames of every timed method of a run (or of ``methods``), and why others have none.

    Returns
    -------
    frames : dict
        method -> :class:`MethodFrames`, in the run's order.
    skipped : dict
        method -> one line saying why it is not animated (not certified, not timed).
    """
    problem = outcome.problem
    robot = problem.robot
    frames: dict[str, MethodFrames] = {}
    skipped: dict[str, str] = {}
    for method, run in outcome.runs.items():
        if methods is not None and method not in methods:
            continue
        prof = run.timing.profile
        if prof is None:
            if not run.result.certified:
                skipped[method] = f"not certified ({run.result.status})"
            else:
                skipped[method] = run.timing.note or "not timed"
            continue
        path = timed_path(problem, run.result.path, run.timing.path)
        idx = frame_indices(prof.t, fps)
        u = np.clip(np.asarray(prof.u, dtype=float)[idx], 0.0, 1.0)
        dense = np.linspace(0.0, 1.0, 301)
        trace = robot_points(robot, *path.curve(dense)).tool
        forces = None
        if problem.force_limits is not None and prof.forces is not None:
            forces = np.asarray(prof.forces, dtype=float)[idx]
        frames[method] = method_frames(
            problem,
            method,
            np.asarray(prof.t, dtype=float)[idx],
            u,
            *path.curve(u),
            trace,
            prof.duration_s,
            forces,
        )
    return frames, skipped


def nominal_tool_path(problem: Problem, n: int = 201) -> np.ndarray:
    """The end-effector point along the nominal septic path, shape (n, 3), base frame, mm."""
    u = np.linspace(0.0, 1.0, n)
    try:  # a task of several waypoints has its own nominal path
        poses = np.asarray(nominal_of(problem).poses(u), dtype=float)
    except Exception:  # a plain start-to-goal problem: the septic
        from hybrid_opt.paths import nominal_poses

        poses = nominal_poses(problem.start, problem.goal, u)
    deltas = np.broadcast_to(np.asarray(problem.delta, dtype=float), (n, 3))
    return robot_points(problem.robot, poses, deltas).tool
