"""Figures (PNG): what each figure of a run shows, computed from the run, and their drawing.

Each figure is a job, its name and its plain data (:func:`figure_jobs`: numbers, arrays and
text), drawn by :mod:`hybrid_opt.outputs._figure_draw` (matplotlib's Agg canvas): by the
command's drawing process and a child of its own where
:func:`~hybrid_opt.outputs.start_drawer` started one, else by this process and a forked child
(:func:`plot_results`).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hybrid_opt._runtime import forked
from hybrid_opt.certify import check_poses, dense_u
from hybrid_opt.outputs import _drawer
from hybrid_opt.outputs._drawer import THEIRS

if TYPE_CHECKING:
    from hybrid_opt.problem import Problem

#: the figures' files in the order :func:`plot_results` returns them
ORDER = ("platforms.png", "delta.png", "measures.png", "profiles.png", "forces.png")


def platform_centres(robot, poses, deltas) -> tuple[np.ndarray, np.ndarray]:
    """Centres of platforms A and E in the base frame, each (N, 3) mm: E sits on A's z axis
    at ``h_tri + z_T`` (docs/model.md, T_AE)."""
    sp = robot.split(poses, deltas)
    lift = robot.geometry.h_tri + sp["q_tri"][:, 0]
    return sp["p_a"], sp["p_a"] + sp["r_a"][:, :, 2] * lift[:, None]


def platforms_data(problem: Problem, results: dict) -> dict:
    """:func:`~hybrid_opt.outputs._figure_draw.draw_platforms`' data: each method's
    platform A and E centres (mm) on its dense u."""
    lines = []
    for method, res in results.items():
        u = dense_u(len(res.path.u), 4)
        p_a, e = platform_centres(problem.robot, *res.path.curve(u))
        lines.append({"method": method, "u": u, "a": p_a, "e": e})
    return {"name": problem.name, "lines": lines}


def delta_data(problem: Problem, results: dict) -> dict:
    """:func:`~hybrid_opt.outputs._figure_draw.draw_delta`' data: each method's Delta(u)."""
    lines = []
    for method, res in results.items():
        u = dense_u(len(res.path.u), 4)
        _, d = res.path.curve(u)
        lines.append({"method": method, "u": u, "d": d})
    return {"name": problem.name, "bounds": tuple(problem.delta_bounds), "lines": lines}


def measures_data(problem: Problem, results: dict) -> dict:
    """:func:`~hybrid_opt.outputs._figure_draw.draw_measures`' data: each method's ratios
    and smallest stroke margin (mm) on its dense u, and the margins."""
    lines = []
    for method, res in results.items():
        u = dense_u(len(res.path.u), 4)
        chk = check_poses(problem, *res.path.curve(u))
        lines.append(
            {
                "method": method,
                "u": u,
                "hex": chk.det_hex_ratio,
                "tri": chk.det_tri_ratio,
                "stroke": chk.stroke_margin.min(axis=1),
            }
        )
    m = problem.margins
    return {
        "name": problem.name,
        "margins": (m.det_hex_ratio, m.det_tri_ratio, m.stroke),
        "lines": lines,
    }


def profiles_data(problem: Problem, profiles: dict) -> dict | None:
    """:func:`~hybrid_opt.outputs._figure_draw.draw_profiles`' data: each timed method's
    legs (mm), speeds (mm/s), accelerations (mm/s^2) and jerks against t (s), and the
    limits; None without a profile."""
    if not profiles:
        return None
    robot = problem.robot
    columns = [
        {
            "method": method,
            "duration_s": prof.duration_s,
            "t": prof.t,
            "legs": prof.legs,
            "speeds": prof.speeds,
            "accels": prof.accels,
            "jerks": getattr(prof, "jerks", None),
        }
        for method, prof in profiles.items()
    ]
    return {
        "name": problem.name,
        "legs": (robot.leg_min.min(), robot.leg_max.max()),
        "v_max": problem.v_max.max(),
        "a_max": problem.a_max.max(),
        "j_max": None if problem.j_max is None else problem.j_max.max(),
        "columns": columns,
    }


def forces_data(problem: Problem, profiles: dict) -> dict | None:
    """:func:`~hybrid_opt.outputs._figure_draw.draw_forces`' data: each timed method's leg
    forces (N) under the moving load against t (s), f_max and the caps; None without force
    limits or without a timed profile."""
    timed = {m: p for m, p in profiles.items() if getattr(p, "forces", None) is not None}
    if problem.force_limits is None or not timed:
        return None
    columns = [
        {"method": m, "t": p.t, "forces": p.forces, "ratio": p.max_dynamic_force_ratio}
        for m, p in timed.items()
    ]
    return {
        "name": problem.name,
        "f_max": problem.robot.f_max.max(),
        "cap": problem.force_limits.max(),
        "columns": columns,
    }


def figure_jobs(
    problem: Problem, results: dict, profiles: dict
) -> list[tuple[str, Callable[[], dict | None]]]:
    """A run's figures as jobs: each one's name (a key of
    :data:`~hybrid_opt.outputs._figure_draw.DRAW`) and the call that computes its data
    (None: the figure has nothing to show), in the order platforms, delta, measures,
    profiles, forces."""
    return [
        ("platforms", lambda: platforms_data(problem, results)),
        ("delta", lambda: delta_data(problem, results)),
        ("measures", lambda: measures_data(problem, results)),
        ("profiles", lambda: profiles_data(problem, profiles)),
        ("forces", lambda: forces_data(problem, profiles)),
    ]


def _computed(jobs) -> list[tuple[str, dict]]:
    """The jobs with their data, those with nothing to show left out."""
    out = [(name, data()) for name, data in jobs]
    return [(name, d) for name, d in out if d is not None]


def plot_results(
    directory, problem: Problem, results: dict, profiles: dict, meanwhile=None
) -> list[Path]:
    """Write every figure into ``directory``; returns their paths (platforms, delta,
    measures, profiles, and forces under a load).

    Where the command started its drawing process (:func:`~hybrid_opt.outputs.start_drawer`:
    matplotlib imported while the command planned), this process computes every figure's
    data and hands them to it: it draws platforms and measures, and a forked child of its own
    the rest (:data:`~hybrid_opt.outputs._drawer.THEIRS`: delta, profiles, forces).
    Otherwise, with two processors or more, a forked child of this process draws those
    while this process draws platforms and measures. A drawing process or child that fails
    or hangs leaves its figures to this process.

    ``meanwhile`` (a callable, or None) is called once in this process, once the drawing has
    started elsewhere (before this process's own figures), so that its work overlaps it
    (:func:`hybrid_opt.runs.write`: the CSV files, 0.05-0.09 s on the paper's example); what
    it raises is raised here, the drawing stopped first.
    """
    directory = Path(directory)
    jobs = figure_jobs(problem, results, profiles)
    drawn = _by_the_drawer(directory, lambda: _computed(jobs), meanwhile)
    if drawn is not None:
        return sorted(drawn, key=lambda p: ORDER.index(p.name))
    theirs = [j for j in jobs if j[0] in THEIRS]
    child = forked.start(lambda folder: _draw_here(folder, _computed(theirs)))
    try:
        if meanwhile is not None:
            meanwhile()
        ours = _draw_here(directory, _computed([j for j in jobs if j[0] not in THEIRS]))
    except BaseException:
        if child is not None:
            child.cancel()
        raise
    drawn = child.collect(directory) if child is not None else None
    if drawn is None:  # no child, or it failed: drawn here
        drawn = _draw_here(directory, _computed(theirs))
    return sorted(ours + drawn, key=lambda p: ORDER.index(p.name))


def _by_the_drawer(directory: Path, compute, meanwhile=None) -> list[Path] | None:
    """The figures of ``compute()`` (jobs with their data) drawn by the command's waiting
    drawing process, or here where it fails, ``meanwhile`` called once in between; None
    when no drawing process waits (nothing done). An error computing the jobs stops the
    drawing process and is raised."""
    drawer = _drawer.claim()
    if drawer is None:
        return None
    try:
        directory.mkdir(parents=True, exist_ok=True)
        jobs = compute()
    except BaseException:  # the drawing process goes with the error
        drawer.stop()
        raise
    drawn = drawer.draw(jobs, directory, meanwhile)
    return _draw_here(directory, jobs) if drawn is None else drawn


def _draw_here(directory: Path, jobs: list[tuple[str, dict]]) -> list[Path]:
    """Draw jobs in this process (matplotlib imported here, if it is not yet)."""
    from hybrid_opt.outputs._figure_draw import draw

    return draw(directory, jobs)


def task_jobs(outcome, profiles: dict) -> list[tuple[str, dict]]:
    """A task's figure jobs with their data: ``task`` (platform E's centre, mm, of each
    method along every segment, and the waypoints) and, where a method is timed,
    ``task_profiles`` (the whole task's actuator table rows against t, s)."""
    task = outcome.task
    lines = []
    for method in outcome.methods:
        for k, seg in enumerate(outcome.segments):
            path = seg.runs[method].result.path
            u = dense_u(len(path.u), 4)
            _, e = platform_centres(task.robot, *path.curve(u))
            lines.append({"method": method, "k": k, "u": u, "e": e})
    marks = [[k + x for x in (0.0, *seg.via_u, 1.0)] for k, seg in enumerate(task.segments)]
    jobs = [("task", {"name": task.name, "lines": lines, "marks": marks})]
    timed = {m: t for m, t in profiles.items() if t is not None}
    if timed:
        first = task.segments[0]
        columns = []
        for method, table in timed.items():
            t = table[:, 1]
            columns.append(
                {
                    "method": method,
                    "t": t,
                    "legs": table[:, 3:12],
                    "speeds": table[:, 12:21],
                    "accels": table[:, 21:30],
                    "starts": [
                        float(t[np.argmax(table[:, 0] == k)]) for k in range(len(task.segments))
                    ],
                }
            )
        jobs.append(
            (
                "task_profiles",
                {
                    "name": task.name,
                    "v_max": first.v_max.max(),
                    "a_max": first.a_max.max(),
                    "columns": columns,
                },
            )
        )
    return jobs


def plot_task(directory, outcome, profiles: dict) -> list[Path]:
    """The figures of a task (a ``TaskRun`` of :mod:`hybrid_opt.runs`): ``task.png``,
    platform E's centre (x, y, z, mm) of each method along the whole task (segment k spans
    [k, k + 1] of the abscissa) with every waypoint marked, and ``profiles.png``, the
    actuator lengths, speeds and accelerations of the whole timed task against t (s).
    ``profiles`` maps each method to its whole-task profile table (the rows of its profile
    CSV, segment first) or None when it was not timed. Drawn by the command's drawing
    process where one waits (:func:`plot_results`), else here."""
    directory = Path(directory)
    drawn = _by_the_drawer(directory, lambda: task_jobs(outcome, profiles))
    if drawn is None:  # no drawing process: drawn here
        drawn = _draw_here(directory, task_jobs(outcome, profiles))
    return sorted(drawn, key=lambda p: p.name != "task.png")
