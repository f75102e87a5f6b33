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
from matplotlib.ticker import MaxNLocator

from hybrid_opt._runtime import forked
from hybrid_opt._runtime.atomic import replace_atomic
from hybrid_opt.certify import check_poses, dense_u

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
    at ``h_tri + z_T`` (docs/model.md, T_AE)."""
    sp = robot.split(poses, deltas)
    lift = robot.geometry.h_tri + sp["q_tri"][:, 0]
    return sp["p_a"], sp["p_a"] + sp["r_a"][:, :, 2] * lift[:, None]


def plot_platforms(directory: Path, problem: Problem, results: dict) -> Path:
    """The paper's Figures 3-8: platform A and platform E centres in x, y, z along u (mm)."""
    fig, axes = _subplots(2, 3, figsize=(10.7, 6.7), sharex=True)
    for method, res in results.items():
        u = dense_u(len(res.path.u), 4)
        p_a, e = platform_centres(problem.robot, *res.path.curve(u))
        for k in range(3):
            axes[0, k].plot(u, p_a[:, k], **_style(method))
            axes[1, k].plot(u, e[:, k], **_style(method))
    for k, name in enumerate("xyz"):
        _title(axes[0, k], f"platform A centre, {name} (mm)")
        _title(axes[1, k], f"platform E centre, {name} (mm)")
        axes[1, k].set_xlabel("u")
    axes[0, 0].legend()
    return _save(
        fig,
        directory / "platforms.png",
        f"{problem.name}: platforms along the path (paper Figs. 3-8)",
    )


def plot_delta(directory: Path, problem: Problem, results: dict) -> Path:
    """The split factor Delta(u) (z, alpha, beta) of each method."""
    fig, ax = _subplots(figsize=(7, 4.3))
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
    _title(ax, f"{problem.name}: split factor Delta(u)")
    ax.legend()
    return _save(fig, directory / "delta.png")


def plot_measures(directory: Path, problem: Problem, results: dict) -> Path:
    """Both ratios and the smallest stroke margin along u, with the margins drawn."""
    fig, axes = _subplots(3, 1, figsize=(7, 8.5), sharex=True)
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
    return _save(
        fig, directory / "measures.png", f"{problem.name}: singularity measures along the path"
    )


def plot_profiles(directory: Path, problem: Problem, profiles: dict) -> Path | None:
    """Actuator lengths, speeds and accelerations against time, with their limits; a jerk
    row when a profile is jerk-limited."""
    if not profiles:
        return None
    methods = list(profiles)
    jerk = any(getattr(p, "jerks", None) is not None for p in profiles.values())
    rows = 4 if jerk else 3
    fig, axes = _subplots(
        rows, len(methods), figsize=(5 * len(methods), 2.8 * rows), squeeze=False, sharey="row"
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
        _title(axes[0, c], f"{method}: {prof.duration_s:.2f} s")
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
    return _save(
        fig,
        directory / "profiles.png",
        f"{problem.name}: time-optimal actuator profiles (limits in red)",
    )


def plot_forces(directory: Path, problem: Problem, profiles: dict) -> Path | None:
    """``forces.png``: each timed method's nine leg forces under the moving load against
    time (N, compression positive), with the caps ``(1 - margins.force) f_max`` (dashed) and
    ``f_max`` in red; None without force limits or without a timed profile."""
    timed = {m: p for m, p in profiles.items() if getattr(p, "forces", None) is not None}
    if problem.force_limits is None or not timed:
        return None
    fig, axes = _subplots(1, len(timed), figsize=(5 * len(timed), 3.6), squeeze=False)
    for c, (method, prof) in enumerate(timed.items()):
        ax = axes[0, c]
        for i in range(9):
            ax.plot(prof.t, prof.forces[:, i], label=f"f{i + 1}")
        for sign in (1, -1):
            ax.axhline(sign * problem.robot.f_max.max(), color="red", linewidth=1)
            ax.axhline(sign * problem.force_limits.max(), color="red", linewidth=1, ls="--")
        ratio = prof.max_dynamic_force_ratio
        _title(ax, f"{method}: largest |f| / f_max {ratio:.3f}")
        ax.set_xlabel("t (s)")
    axes[0, 0].set_ylabel("leg force (N, compression > 0)")
    axes[0, 0].legend(ncol=3, fontsize=7)
    return _save(fig, directory / "forces.png", f"{problem.name}: actuator forces under the load")


@_literal_text
def plot_results(
    directory, problem: Problem, results: dict, profiles: dict, meanwhile=None
) -> list[Path]:
    """Write every figure into ``directory``; returns their paths (platforms, delta,
    measures, profiles).

    With two processors or more, a forked child draws the profiles and delta figures
    (about half the drawing: 0.42 + 0.10 s of CPU on the paper's example, against 0.35 +
    0.20 s for platforms and measures) while this process draws the other two; a child
    that fails or hangs leaves its figures to this process.

    ``meanwhile`` (a callable, or None) is called in this process once the child is
    started, before this process's own figures, so that its work overlaps the child's
    drawing (:func:`hybrid_opt.runs.write`: the CSV files, 0.05-0.09 s on the paper's
    example); what it raises is raised here, the child killed first.
    """
    directory = Path(directory)

    def theirs(folder: Path) -> list[Path]:
        return _existing(
            [
                plot_delta(folder, problem, results),
                plot_profiles(folder, problem, profiles),
                plot_forces(folder, problem, profiles),
            ]
        )

    child = forked.start(theirs)
    try:
        if meanwhile is not None:
            meanwhile()
        ours = [
            plot_platforms(directory, problem, results),
            plot_measures(directory, problem, results),
        ]
    except BaseException:
        if child is not None:
            child.cancel()
        raise
    drawn = child.collect(directory) if child is not None else None
    if drawn is None:  # no child, or it failed: drawn here
        drawn = theirs(directory)
    order = ("platforms.png", "delta.png", "measures.png", "profiles.png", "forces.png")
    return sorted(ours + drawn, key=lambda p: order.index(p.name))


def _existing(paths: list) -> list[Path]:
    return [p for p in paths if p is not None]


@_literal_text
def plot_task(directory, outcome, profiles: dict) -> list[Path]:
    """The figures of a task (a ``TaskRun`` of :mod:`hybrid_opt.runs`): ``task.png``,
    platform E's centre (x, y, z, mm) of each method along the whole task (segment k spans
    [k, k + 1] of the abscissa) with every waypoint marked, and ``profiles.png``, the
    actuator lengths, speeds and accelerations of the whole timed task against t (s).
    ``profiles`` maps each method to its whole-task profile table (the rows of its profile
    CSV, segment first) or None when it was not timed."""
    directory = Path(directory)
    task = outcome.task
    robot = task.robot
    fig, axes = _subplots(3, 1, figsize=(8.6, 8.5), sharex=True)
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
    out = [
        _save(fig, directory / "task.png", f"{task.name}: the task's path through its waypoints")
    ]
    timed = {m: t for m, t in profiles.items() if t is not None}
    if timed:
        first = task.segments[0]
        fig, axes = _subplots(3, len(timed), figsize=(5 * len(timed), 8.5), squeeze=False)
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
            _title(axes[0, c], f"{method}: {t[-1]:.2f} s (dwells included)")
            axes[2, c].set_xlabel("t (s)")
        axes[0, 0].set_ylabel("length (mm)")
        axes[1, 0].set_ylabel("speed (mm/s)")
        axes[2, 0].set_ylabel("acceleration (mm/s^2)")
        axes[0, 0].legend(ncol=3, fontsize=7)
        out.append(
            _save(
                fig,
                directory / "profiles.png",
                f"{task.name}: actuator profiles of the whole task (limits in red)",
            )
        )
    return out


def _title(ax, text: str) -> None:
    """An axes' title at a fixed height above it: matplotlib's automatic title position
    measures the axes' tick labels at every draw (about a sixth of the drawing time); the
    room for the title, and for an offset text, is in :func:`_layout`."""
    ax.set_title(text, y=1.0)


#: at most this many intervals between an axis' major ticks (matplotlib's default locator
#: allows 9): the tick objects and their labels are most of the drawing; the four figures of
#: the paper's solve took 18 % less CPU with 5 (medians of 4: 1.11 -> 0.90 s)
TICK_BINS = 5


class _InViewLocator(MaxNLocator):
    """:class:`~matplotlib.ticker.MaxNLocator` giving only the ticks inside the axis' view.

    MaxNLocator adds one beyond each end, which matplotlib makes a tick object of (five
    artists) and then leaves undrawn; without them the paper's four figures took 13 % less
    time (medians of 6: 1.46 -> 1.27 s) and are the same pixels. The tolerance is ten times
    matplotlib's own test of a tick to draw (``_interval_contains_close``), so every tick it
    draws is kept."""

    def __call__(self):
        locs = np.asarray(super().__call__())
        lo, hi = sorted(self.axis.get_view_interval())
        tol = 1e-9 * (hi - lo)
        return locs[(locs >= lo - tol) & (locs <= hi + tol)]


def _subplots(*args, figsize, **kwargs):
    fig = Figure(figsize=figsize)
    axes = fig.subplots(*args, **kwargs)
    for ax in np.ravel(axes):  # steps as matplotlib's default locator: 0.25, not 0.3
        ax.xaxis.set_major_locator(_InViewLocator(TICK_BINS, steps=[1, 2, 2.5, 5, 10]))
        ax.yaxis.set_major_locator(_InViewLocator(TICK_BINS, steps=[1, 2, 2.5, 5, 10]))
    return fig, axes


# --- layout: fixed margins from the text each figure carries, drawn once -------------------
#
# ``savefig(bbox_inches="tight")`` drew every figure twice (once to measure it) and a
# constrained layout measures every artist too; here the margins are computed before the one
# draw from what the text will be: each axes' title and labels, its tick labels as the
# locator and formatter will write them (their characters' advance widths in DejaVu Sans,
# matplotlib's default font, rounded up), and the figure's title, wrapped to the figure's
# width. Sizes in inches.

_PAD = 0.12  # the figure's outer border
_GAP = 0.3  # between neighbouring axes, beyond their labels
_CHAR_EM = {"-": 0.84, "\u2212": 0.84, ".": 0.32, ",": 0.32, " ": 0.32, "+": 0.84, "e": 0.62}
_LINE = 1.3  # the height of a line of text, in units of its size


def _points(key: str) -> float:
    from matplotlib.font_manager import FontProperties

    return FontProperties(size=_rc(key)).get_size_in_points()


def _rc(key: str):
    import matplotlib

    return matplotlib.rcParams[key]


def _text_width(labels, size: float) -> float:
    """Upper estimate of the widest of ``labels`` in inches (digits are 0.64 em)."""
    em = max((sum(_CHAR_EM.get(ch, 0.64) for ch in text) for text in labels), default=0.0)
    return em * size / 72


def _tick_labels(axis) -> tuple[list[str], str]:
    """The major tick labels the axis will draw at its current limits, and its offset text."""
    lo, hi = sorted(axis.get_view_interval())
    eps = 1e-9 * max(abs(lo), abs(hi), 1.0)
    locs = [v for v in axis.get_major_locator()() if lo - eps <= v <= hi + eps]
    fmt = axis.get_major_formatter()
    labels = fmt.format_ticks(locs)
    offset = fmt.get_offset() if hasattr(fmt, "get_offset") else ""
    return labels, offset


def _wrap(text: str, width: float, size: float) -> str:
    """``text`` broken into lines of at most ``width`` inches at ``size`` points (a long
    problem name), by the same upper estimate of a character's width."""
    import textwrap

    chars = max(16, int(width * 72 / (0.64 * size)))
    if len(text) <= chars:
        return text
    return "\n".join(textwrap.wrap(text, chars, break_on_hyphens=False)) or text


def _layout(fig, suptitle: str) -> None:
    """Place the axes of ``fig`` (one grid of subplots) with margins that fit their text, and
    the figure's title above them; titles wider than their space are wrapped."""
    w, h = fig.get_size_inches()
    axes = fig.axes
    nrows, ncols = axes[0].get_subplotspec().get_gridspec().get_geometry()
    tick = _points("xtick.labelsize")
    label = _points("axes.labelsize")
    title = _points("axes.titlesize")
    size = _points("figure.titlesize")
    line = _LINE / 72
    tick_room = (_rc("xtick.major.size") + _rc("xtick.major.pad")) / 72
    label_room = _rc("axes.labelpad") / 72
    left = [0.0] * ncols  # room each column needs on its left
    above = [0.0] * nrows  # ... each row above its axes
    below = [0.0] * nrows  # ... each row below them
    for ax in axes:
        ss = ax.get_subplotspec()
        r, c = ss.rowspan.start, ss.colspan.start
        room_left = 0.0
        if ax.yaxis.get_tick_params().get("labelleft", True):
            labels, offset = _tick_labels(ax.yaxis)
            room_left = tick_room + _text_width(labels, tick)
            if offset:  # drawn above the axes' top left corner
                above[r] = max(above[r], line * tick + 0.05)
        if ax.get_ylabel():
            room_left += label_room + line * label * (ax.get_ylabel().count("\n") + 1)
        left[c] = max(left[c], room_left)
        room_below = 0.0
        if ax.xaxis.get_tick_params().get("labelbottom", True):
            labels, offset = _tick_labels(ax.xaxis)
            room_below = tick_room + line * tick * (1 + bool(offset))
        if ax.get_xlabel():
            room_below += label_room + line * label
        below[ss.rowspan.stop - 1] = max(below[ss.rowspan.stop - 1], room_below)
    lft, rgt = _PAD + left[0], _PAD + 0.15  # the last x tick label overhangs its axes
    wgap = max(_GAP + x for x in left[1:]) if ncols > 1 else 0.0
    aw = (w - lft - rgt - (ncols - 1) * wgap) / ncols  # each axes' width
    for ax in axes:
        if ax.get_title():
            ss = ax.get_subplotspec()
            span = aw * len(ss.colspan) + wgap * (len(ss.colspan) - 1)
            text = _wrap(ax.get_title(), span, title)
            ax.set_title(text, y=1.0)
            room = _rc("axes.titlepad") / 72 + line * title * (text.count("\n") + 1)
            above[ss.rowspan.start] = max(above[ss.rowspan.start], room)
    top = _PAD + above[0]
    if suptitle:
        text = _wrap(suptitle, w - 2 * _PAD, size)
        fig.suptitle(text, y=1 - _PAD / h, va="top", fontsize=size)
        top += line * size * (text.count("\n") + 1) + 0.1
    bottom = _PAD + below[-1]
    hgap = max(_GAP + below[r] + above[r + 1] for r in range(nrows - 1)) if nrows > 1 else 0.0
    ah = (h - top - bottom - (nrows - 1) * hgap) / nrows  # each axes' height
    # subplots_adjust's spaces are fractions of the mean axes width / height
    fig.subplots_adjust(
        left=lft / w,
        right=1 - rgt / w,
        bottom=bottom / h,
        top=1 - top / h,
        wspace=wgap / aw if aw > 0 else 0.2,
        hspace=hgap / ah if ah > 0 else 0.2,
    )


def _save(fig, target: Path, suptitle: str = "") -> Path:
    """Lay ``fig`` out (:func:`_layout`) and write it, drawn once."""
    _layout(fig, suptitle)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_name(f".{target.name}.tmp.png")
    # zlib level 1: a third less time to encode than the default 6, files ~10 % larger
    fig.savefig(tmp, dpi=110, pil_kwargs={"compress_level": 1})
    return replace_atomic(tmp, target)
