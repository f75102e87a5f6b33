"""Figures (PNG, matplotlib's Agg canvas). The only module that imports matplotlib.

Figures are made with :class:`matplotlib.figure.Figure` directly, not pyplot, so no global
back-end is chosen or changed for the caller and nothing needs a display.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.figure import Figure

from hybrid_opt.certify import dense_u
from hybrid_opt.feasibility import check_poses

if TYPE_CHECKING:
    from hybrid_opt.problem import Problem


def _literal_text(fn):
    """Draw with ``$`` taken literally: a problem's name is text, not TeX (a name with an odd
    number of ``$`` made matplotlib's mathtext fail after the whole plan)."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        import matplotlib

        with matplotlib.rc_context({"text.parse_math": False}):
            return fn(*args, **kwargs)

    return wrapper


STYLE = {"nominal": ":", "greedy": "--", "optimal": "-", "optimal_fast": "-."}
COLOURS = {
    "nominal": "0.5",
    "greedy": "tab:orange",
    "optimal": "tab:blue",
    "optimal_fast": "tab:green",
}


def _style(method: str) -> dict:
    return {
        "linestyle": STYLE.get(method, "-."),
        "color": COLOURS.get(method, "tab:purple"),
        "label": method,
    }


def platform_centres(robot, poses, deltas) -> tuple[np.ndarray, np.ndarray]:
    """Centres of platforms A and E in the base frame, each (N, 3) mm: E sits on A's z axis
    at ``h_tri + z_T`` (MODEL.md, T_AE)."""
    sp = robot.split(poses, deltas)
    lift = robot.geometry.h_tri + sp["q_tri"][:, 0]
    return sp["p_a"], sp["p_a"] + sp["r_a"][:, :, 2] * lift[:, None]


def plot_platforms(directory: Path, problem: Problem, results: dict) -> Path:
    """The paper's Figures 3-8: platform A and platform E centres in x, y, z along u (mm)."""
    fig, axes = _subplots(2, 3, figsize=(13, 7), sharex=True)
    for method, res in results.items():
        u = dense_u(len(res.path.u), 4)
        p_a, e = platform_centres(problem.robot, *res.path.curve(u))
        for k in range(3):
            axes[0, k].plot(u, p_a[:, k], **_style(method))
            axes[1, k].plot(u, e[:, k], **_style(method))
    for k, name in enumerate("xyz"):
        axes[0, k].set_title(f"platform A centre, {name} (mm)")
        axes[1, k].set_title(f"platform E centre, {name} (mm)")
        axes[1, k].set_xlabel("u")
    axes[0, 0].legend()
    fig.suptitle(f"{problem.name}: platforms along the path (paper Figs. 3-8)")
    return _save(fig, directory / "platforms.png")


def plot_delta(directory: Path, problem: Problem, results: dict) -> Path:
    """The split factor Delta(u) (z, alpha, beta) of each method."""
    fig, ax = _subplots(figsize=(8, 4.5))
    for method, res in results.items():
        u = dense_u(len(res.path.u), 4)
        _, d = res.path.curve(u)
        st = _style(method)
        if np.allclose(d[:, 0], d[:, 1]) and np.allclose(d[:, 0], d[:, 2]):
            ax.plot(u, d[:, 0], **st)
            continue
        for k, name, alpha in ((0, "z", 1.0), (1, "alpha", 0.6), (2, "beta", 0.3)):
            ax.plot(
                u,
                d[:, k],
                linestyle=st["linestyle"],
                color=st["color"],
                alpha=alpha,
                label=f"{method} ({name})",
            )
    lo, hi = problem.delta_bounds
    ax.axhline(lo, color="k", linewidth=0.5)
    ax.axhline(hi, color="k", linewidth=0.5)
    ax.set_xlabel("u")
    ax.set_ylabel("Delta")
    ax.set_title(f"{problem.name}: split factor Delta(u)")
    ax.legend()
    return _save(fig, directory / "delta.png")


def plot_measures(directory: Path, problem: Problem, results: dict) -> Path:
    """Both ratios and the smallest stroke margin along u, with the margins drawn."""
    fig, axes = _subplots(3, 1, figsize=(8, 9), sharex=True)
    for method, res in results.items():
        u = dense_u(len(res.path.u), 4)
        chk = check_poses(problem, *res.path.curve(u))
        st = _style(method)
        axes[0].plot(u, chk.det_hex_ratio, **st)
        axes[1].plot(u, chk.det_tri_ratio, **st)
        axes[2].plot(u, chk.stroke_margin.min(axis=1), **st)
    for ax, eps, name in (
        (axes[0], problem.margins.det_hex_ratio, "det_hex_ratio"),
        (axes[1], problem.margins.det_tri_ratio, "det_tri_ratio"),
        (axes[2], problem.margins.stroke, "min stroke margin (mm)"),
    ):
        ax.axhline(eps, color="red", linewidth=1, label="margin")
        ax.set_ylabel(name)
    axes[0].legend()
    axes[2].set_xlabel("u")
    fig.suptitle(f"{problem.name}: singularity measures along the path")
    return _save(fig, directory / "measures.png")


def plot_profiles(directory: Path, problem: Problem, profiles: dict) -> Path | None:
    """Actuator lengths, speeds and accelerations against time, with their limits; a jerk
    row when a profile is jerk-limited (issue 11)."""
    if not profiles:
        return None
    methods = list(profiles)
    jerk = any(getattr(p, "jerks", None) is not None for p in profiles.values())
    rows = 4 if jerk else 3
    fig, axes = _subplots(
        rows, len(methods), figsize=(6 * len(methods), 3 * rows), squeeze=False, sharey="row"
    )
    robot = problem.robot
    for c, method in enumerate(methods):
        prof = profiles[method]
        for i in range(9):
            lab = f"l{i + 1}"
            axes[0, c].plot(prof.t, prof.legs[:, i], label=lab)
            axes[1, c].plot(prof.t, prof.speeds[:, i])
            axes[2, c].plot(prof.t, prof.accels[:, i])
        for row, lim in ((0, None), (1, problem.v_max), (2, problem.a_max)):
            if lim is None:
                axes[row, c].axhline(robot.leg_min.min(), color="red", linewidth=1)
                axes[row, c].axhline(robot.leg_max.max(), color="red", linewidth=1)
            else:
                axes[row, c].axhline(lim.max(), color="red", linewidth=1)
                axes[row, c].axhline(-lim.max(), color="red", linewidth=1)
        axes[0, c].set_title(f"{method}: {prof.duration_s:.2f} s")
        if jerk and getattr(prof, "jerks", None) is not None:
            axes[3, c].plot(prof.t, prof.jerks)
            if problem.j_max is not None:
                axes[3, c].axhline(problem.j_max.max(), color="red", linewidth=1)
                axes[3, c].axhline(-problem.j_max.max(), color="red", linewidth=1)
        axes[rows - 1, c].set_xlabel("t (s)")
    axes[0, 0].set_ylabel("length (mm)")
    axes[1, 0].set_ylabel("speed (mm/s)")
    axes[2, 0].set_ylabel("acceleration (mm/s^2)")
    if jerk:
        axes[3, 0].set_ylabel("jerk (mm/s^3)")
    axes[0, 0].legend(ncol=3, fontsize=7)
    fig.suptitle(f"{problem.name}: time-optimal actuator profiles (limits in red)")
    return _save(fig, directory / "profiles.png")


@_literal_text
def plot_results(directory, problem: Problem, results: dict, profiles: dict) -> list[Path]:
    """Write every figure into ``directory``; returns their paths."""
    directory = Path(directory)
    figs = [
        plot_platforms(directory, problem, results),
        plot_delta(directory, problem, results),
        plot_measures(directory, problem, results),
        plot_profiles(directory, problem, profiles),
    ]
    return [f for f in figs if f is not None]


@_literal_text
def plot_task(directory, outcome) -> list[Path]:
    """The figures of a task (:class:`hybrid_opt.task_pipeline.TaskRun`): ``task.png``,
    platform E's centre (x, y, z, mm) of each method along the whole task (segment k spans
    [k, k + 1] of the abscissa) with every waypoint marked, and ``profiles.png``, the
    actuator lengths, speeds and accelerations of the whole timed task against t (s)."""
    from hybrid_opt.task_pipeline import task_profile

    directory = Path(directory)
    task = outcome.task
    robot = task.robot
    fig, axes = _subplots(3, 1, figsize=(10, 9), sharex=True)
    for method in outcome.methods:
        for k, seg in enumerate(outcome.segments):
            path = seg.runs[method].result.path
            u = dense_u(len(path.u), 4)
            _, e = platform_centres(robot, *path.curve(u))
            st = _style(method)
            if k:
                st = {**st, "label": None}
            for c in range(3):
                axes[c].plot(k + u, e[:, c], **st)
    for k, seg in enumerate(task.segments):
        marks = [k + x for x in (0.0, *seg.via_u, 1.0)]
        for c in range(3):
            for x in marks:
                axes[c].axvline(x, color="0.8", linewidth=0.8, zorder=0)
    for c, name in enumerate("xyz"):
        axes[c].set_ylabel(f"E centre {name} (mm)")
    axes[2].set_xlabel("segment + u (waypoints: grey lines)")
    axes[0].legend()
    fig.suptitle(f"{task.name}: the task's path through its waypoints")
    out = [_save(fig, directory / "task.png")]
    timed = {m: task_profile(outcome, m) for m in outcome.methods}
    timed = {m: t for m, t in timed.items() if t is not None}
    if timed:
        first = task.segments[0]
        fig, axes = _subplots(3, len(timed), figsize=(6 * len(timed), 9), squeeze=False)
        for c, (method, table) in enumerate(timed.items()):
            t = table[:, 1]
            for i in range(9):
                axes[0, c].plot(t, table[:, 3 + i], label=f"l{i + 1}")
                axes[1, c].plot(t, table[:, 12 + i])
                axes[2, c].plot(t, table[:, 21 + i])
            for row, lim in ((1, first.v_max), (2, first.a_max)):
                axes[row, c].axhline(lim.max(), color="red", linewidth=1)
                axes[row, c].axhline(-lim.max(), color="red", linewidth=1)
            starts = [float(t[np.argmax(table[:, 0] == k)]) for k in range(len(task.segments))]
            for x in starts:
                axes[0, c].axvline(x, color="0.8", linewidth=0.8)
            axes[0, c].set_title(f"{method}: {t[-1]:.2f} s (dwells included)")
            axes[2, c].set_xlabel("t (s)")
        axes[0, 0].set_ylabel("length (mm)")
        axes[1, 0].set_ylabel("speed (mm/s)")
        axes[2, 0].set_ylabel("acceleration (mm/s^2)")
        axes[0, 0].legend(ncol=3, fontsize=7)
        fig.suptitle(f"{task.name}: actuator profiles of the whole task (limits in red)")
        out.append(_save(fig, directory / "profiles.png"))
    return out


def _subplots(*args, figsize, **kwargs):
    fig = Figure(figsize=figsize)
    return fig, fig.subplots(*args, **kwargs)


def _save(fig, target: Path) -> Path:
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_name(f".{target.name}.tmp.png")
    fig.savefig(tmp, dpi=110, bbox_inches="tight")
    tmp.replace(target)
    return target
