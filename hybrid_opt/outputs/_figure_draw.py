"""Figures drawn from their plain data (PNG, matplotlib's Agg canvas): the drawing half of
:mod:`hybrid_opt.outputs._figures`, which computes what each figure shows.

A figure's data are numbers, arrays and text only, so that a process that imported nothing
of the stages (the command's drawing process, :mod:`hybrid_opt.outputs._drawer`) can draw
it; this module imports numpy, matplotlib and the atomic file writes, nothing else of the
package. Figures are made with :class:`matplotlib.figure.Figure` directly, not pyplot, so no
global back-end is chosen or changed for the caller and nothing needs a display. Lengths in
mm, times in s, forces in N.
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator, ScalarFormatter

from hybrid_opt._runtime.atomic import replace_atomic

__all__ = ["DRAW", "draw", "draw_one"]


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


def draw_platforms(directory: Path, data: dict) -> Path:
    """``platforms.png``, the paper's Figures 3-8: platform A and platform E centres in x, y,
    z along u (mm). ``data``: ``name``, ``lines`` (each ``method``, ``u`` (N,), ``a`` and
    ``e`` (N, 3) mm)."""
    fig, axes = _subplots(2, 3, figsize=(10.7, 6.7), sharex=True)
    for line in data["lines"]:
        u, p_a, e = line["u"], line["a"], line["e"]
        for k in range(3):
            axes[0, k].plot(u, p_a[:, k], **_style(line["method"]))
            axes[1, k].plot(u, e[:, k], **_style(line["method"]))
    for k, name in enumerate("xyz"):
        _title(axes[0, k], f"platform A centre, {name} (mm)")
        _title(axes[1, k], f"platform E centre, {name} (mm)")
        axes[1, k].set_xlabel("u")
    axes[0, 0].legend()
    return _save(
        fig,
        directory / "platforms.png",
        f"{data['name']}: platforms along the path (paper Figs. 3-8)",
    )


def draw_delta(directory: Path, data: dict) -> Path:
    """``delta.png``: the split factor Delta(u) (z, alpha, beta) of each method, between its
    bounds. ``data``: ``name``, ``bounds`` (lo, hi), ``lines`` (each ``method``, ``u`` (N,),
    ``d`` (N, 3))."""
    fig, ax = _subplots(figsize=(7, 4.3))
    for line in data["lines"]:
        u, d = line["u"], line["d"]
        st = _style(line["method"])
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
                label=f"{line['method']} ({name})",
            )
    lo, hi = data["bounds"]
    ax.axhline(lo, color="k", linewidth=0.5)
    ax.axhline(hi, color="k", linewidth=0.5)
    ax.set_xlabel("u")
    ax.set_ylabel("Delta")
    _title(ax, f"{data['name']}: split factor Delta(u)")
    ax.legend()
    return _save(fig, directory / "delta.png")


def draw_measures(directory: Path, data: dict) -> Path:
    """``measures.png``: both ratios and the smallest stroke margin (mm) along u, with the
    margins drawn. ``data``: ``name``, ``margins`` (det_hex_ratio, det_tri_ratio, stroke
    mm), ``lines`` (each ``method``, ``u``, ``hex``, ``tri``, ``stroke``, all (N,))."""
    fig, axes = _subplots(3, 1, figsize=(7, 8.5), sharex=True)
    for line in data["lines"]:
        st = _style(line["method"])
        axes[0].plot(line["u"], line["hex"], **st)
        axes[1].plot(line["u"], line["tri"], **st)
        axes[2].plot(line["u"], line["stroke"], **st)
    names = ("det_hex_ratio", "det_tri_ratio", "min stroke margin (mm)")
    for ax, eps, name in zip(axes, data["margins"], names, strict=True):
        ax.axhline(eps, color="red", linewidth=1, label="margin")
        ax.set_ylabel(name)
    axes[0].legend()
    axes[2].set_xlabel("u")
    return _save(
        fig, directory / "measures.png", f"{data['name']}: singularity measures along the path"
    )


def draw_profiles(directory: Path, data: dict) -> Path:
    """``profiles.png``: actuator lengths (mm), speeds (mm/s) and accelerations (mm/s^2)
    against time (s), with their limits; a jerk row (mm/s^3) when a profile is
    jerk-limited. ``data``: ``name``, ``legs`` (the least leg_min, the largest leg_max),
    ``v_max``, ``a_max``, ``j_max`` (the largest limit, or None), ``columns`` (each
    ``method``, ``duration_s``, ``t`` (T,), ``legs``, ``speeds``, ``accels`` (T, 9),
    ``jerks`` (T, 9) or None)."""
    columns = data["columns"]
    jerk = any(c["jerks"] is not None for c in columns)
    rows = 4 if jerk else 3
    fig, axes = _subplots(
        rows, len(columns), figsize=(5 * len(columns), 2.8 * rows), squeeze=False, sharey="row"
    )
    for c, col in enumerate(columns):
        _leg_rows(axes[:, c], col)
        _limits(axes[0, c], *data["legs"])
        _limits(axes[1, c], data["v_max"], -data["v_max"])
        _limits(axes[2, c], data["a_max"], -data["a_max"])
        _title(axes[0, c], f"{col['method']}: {col['duration_s']:.2f} s")
        if jerk and col["jerks"] is not None:
            axes[3, c].plot(col["t"], col["jerks"])
            if data["j_max"] is not None:
                _limits(axes[3, c], data["j_max"], -data["j_max"])
        axes[rows - 1, c].set_xlabel("t (s)")
    _leg_labels(axes[:, 0])
    if jerk:
        axes[3, 0].set_ylabel("jerk (mm/s^3)")
    axes[0, 0].legend(ncol=3, fontsize=7)
    return _save(
        fig,
        directory / "profiles.png",
        f"{data['name']}: time-optimal actuator profiles (limits in red)",
    )


def draw_forces(directory: Path, data: dict) -> Path:
    """``forces.png``: each timed method's nine leg forces under the moving load against time
    (N, compression positive), with the caps (dashed) and f_max in red. ``data``: ``name``,
    ``f_max`` and ``cap`` (the largest, N), ``columns`` (each ``method``, ``t`` (T,),
    ``forces`` (T, 9) N, ``ratio`` the largest |f| / f_max)."""
    columns = data["columns"]
    fig, axes = _subplots(1, len(columns), figsize=(5 * len(columns), 3.6), squeeze=False)
    for c, col in enumerate(columns):
        ax = axes[0, c]
        for i in range(9):
            ax.plot(col["t"], col["forces"][:, i], label=f"f{i + 1}")
        for sign in (1, -1):
            ax.axhline(sign * data["f_max"], color="red", linewidth=1)
            ax.axhline(sign * data["cap"], color="red", linewidth=1, ls="--")
        _title(ax, f"{col['method']}: largest |f| / f_max {col['ratio']:.3f}")
        ax.set_xlabel("t (s)")
    axes[0, 0].set_ylabel("leg force (N, compression > 0)")
    axes[0, 0].legend(ncol=3, fontsize=7)
    return _save(fig, directory / "forces.png", f"{data['name']}: actuator forces under the load")


def draw_task(directory: Path, data: dict) -> Path:
    """``task.png``: platform E's centre (x, y, z, mm) of each method along the whole task
    (segment k spans [k, k + 1]), the waypoints as grey lines. ``data``: ``name``,
    ``lines`` (each ``method``, segment ``k``, ``u`` (N,), ``e`` (N, 3) mm), ``marks`` (each
    segment's waypoints on the abscissa)."""
    fig, axes = _subplots(3, 1, figsize=(8.6, 8.5), sharex=True)
    for line in data["lines"]:
        st = _style(line["method"])
        if line["k"]:
            st = {**st, "label": None}
        for c in range(3):
            axes[c].plot(line["k"] + line["u"], line["e"][:, c], **st)
    for marks in data["marks"]:
        for c in range(3):
            for x in marks:
                axes[c].axvline(x, color="0.8", linewidth=0.8, zorder=0)
    for c, name in enumerate("xyz"):
        axes[c].set_ylabel(f"E centre {name} (mm)")
    axes[2].set_xlabel("segment + u (waypoints: grey lines)")
    axes[0].legend()
    return _save(
        fig, directory / "task.png", f"{data['name']}: the task's path through its waypoints"
    )


def draw_task_profiles(directory: Path, data: dict) -> Path:
    """A task's ``profiles.png``: the whole timed task's actuator lengths (mm), speeds
    (mm/s) and accelerations (mm/s^2) against t (s), the first segment's limits in red, the
    segments' starts in grey. ``data``: ``name``, ``v_max``, ``a_max``, ``columns`` (each
    ``method``, ``t`` (T,), ``legs``, ``speeds``, ``accels`` (T, 9), ``starts`` (s))."""
    columns = data["columns"]
    fig, axes = _subplots(3, len(columns), figsize=(5 * len(columns), 8.5), squeeze=False)
    for c, col in enumerate(columns):
        _leg_rows(axes[:, c], col)
        _limits(axes[1, c], data["v_max"], -data["v_max"])
        _limits(axes[2, c], data["a_max"], -data["a_max"])
        for x in col["starts"]:
            axes[0, c].axvline(x, color="0.8", linewidth=0.8)
        _title(axes[0, c], f"{col['method']}: {col['t'][-1]:.2f} s (dwells included)")
        axes[2, c].set_xlabel("t (s)")
    _leg_labels(axes[:, 0])
    axes[0, 0].legend(ncol=3, fontsize=7)
    return _save(
        fig,
        directory / "profiles.png",
        f"{data['name']}: actuator profiles of the whole task (limits in red)",
    )


def _leg_rows(column, col: dict) -> None:
    """The nine legs' lengths, speeds and accelerations against t in a column's first three
    axes (the lengths labelled l1 .. l9)."""
    t = col["t"]
    for i in range(9):
        column[0].plot(t, col["legs"][:, i], label=f"l{i + 1}")
        column[1].plot(t, col["speeds"][:, i])
        column[2].plot(t, col["accels"][:, i])


def _leg_labels(column) -> None:
    column[0].set_ylabel("length (mm)")
    column[1].set_ylabel("speed (mm/s)")
    column[2].set_ylabel("acceleration (mm/s^2)")


def _limits(ax, *values: float) -> None:
    """Limits as red lines, in the order given."""
    for v in values:
        ax.axhline(v, color="red", linewidth=1)


#: each figure's drawing, by the name of its job
DRAW = {
    "platforms": draw_platforms,
    "delta": draw_delta,
    "measures": draw_measures,
    "profiles": draw_profiles,
    "forces": draw_forces,
    "task": draw_task,
    "task_profiles": draw_task_profiles,
}


@_literal_text
def draw_one(directory: Path, name: str, data: dict) -> Path:
    """Draw one figure job (``DRAW[name]``) into ``directory``; its path."""
    return DRAW[name](Path(directory), data)


def draw(directory: Path, jobs) -> list[Path]:
    """Draw ``(name, data)`` jobs into ``directory``, in order; their paths."""
    return [draw_one(directory, name, data) for name, data in jobs]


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
    time (medians of 6: 1.46 -> 1.27 s). The tolerance is ten times matplotlib's own test of
    a tick to draw (``_interval_contains_close``), so every tick it draws is kept; the
    labels' format comes from all of MaxNLocator's ticks (:class:`_FullTicksFormatter`), so
    the pixels are those of MaxNLocator."""

    def __call__(self):
        locs = np.asarray(super().__call__())
        lo, hi = sorted(self.axis.get_view_interval())
        tol = 1e-9 * (hi - lo)
        return locs[(locs >= lo - tol) & (locs <= hi + tol)]


class _FullTicksFormatter(ScalarFormatter):
    """matplotlib's ScalarFormatter, its format (the decimals) taken from every tick
    MaxNLocator gives, those beyond the view included, as with MaxNLocator itself: on an
    axis whose data are constant but for rounding, the in-view ticks alone asked for other
    decimals (``7.5000`` for ``7.5``)."""

    def set_locs(self, locs):
        locator = self.axis.get_major_locator() if self.axis is not None else None
        if isinstance(locator, _InViewLocator):
            locs = MaxNLocator.__call__(locator)
        super().set_locs(locs)


def _subplots(*args, figsize, **kwargs):
    fig = Figure(figsize=figsize)
    axes = fig.subplots(*args, **kwargs)
    for ax in np.ravel(axes):  # steps as matplotlib's default locator: 0.25, not 0.3
        for axis in (ax.xaxis, ax.yaxis):
            axis.set_major_locator(_InViewLocator(TICK_BINS, steps=[1, 2, 2.5, 5, 10]))
            axis.set_major_formatter(_FullTicksFormatter())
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
