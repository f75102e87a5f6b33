"""Figures of a workspace map (PNG, matplotlib's Agg canvas), imported only to draw."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hybrid_opt._runtime import forked
from hybrid_opt._runtime.atomic import replace_atomic

__all__ = ["plot_workspace"]

_MAX_SLICES = 6
#: the slices' layout, inches: a slice's width and height, the margins around them (the
#: left one for the y labels, the right one for the colour bar and its label), the gaps
#: between slices, the room for the figure's title and for the legend below
_SIDE_IN, _HIGH_IN = 3.5, 2.75
_LEFT_IN, _RIGHT_IN, _GAP_X_IN, _GAP_Y_IN = 0.8, 1.25, 0.4, 0.45
_TITLE_IN, _BOTTOM_IN, _LEGEND_IN = 0.65, 0.55, 0.35
#: colours of the poses feasible only between grid Deltas and of the undecided ones
_BETWEEN, _UNDECIDED = "#ff7f0e", "#d62728"


def plot_workspace(
    folder: Path,
    grid,
    feasible,
    margin_best,
    deltas,
    per_delta,
    diag,
    n,
    title: str = "",
    verdict=None,
    meanwhile=None,
) -> None:
    """Write ``workspace_slices.png`` and ``workspace_volume.png`` into ``folder``.

    With two processors (:func:`hybrid_opt._runtime.forked.start`) a forked child draws the
    slices (0.53 s of the 10^6-pose map's 0.77 s of figures) while this process calls
    ``meanwhile`` (a callable or None: :func:`hybrid_opt.runs.run_workspace` writes
    ``workspace.csv`` then) and draws the volume figure; a child that fails or hangs leaves
    the slices to this process. What ``meanwhile`` raises is raised here, the child killed
    first.

    Parameters
    ----------
    folder : Path
    grid : hybrid_opt.runs._workspace_grid.Grid
    feasible : np.ndarray of bool, shape (N,)
    margin_best : np.ndarray, shape (N,)
        The best normalised margin of each pose.
    deltas : np.ndarray, shape (K, 3)
    per_delta : np.ndarray, shape (K,)
        Admissible poses at each Delta.
    diag : np.ndarray of int
        Indices of the scalar Deltas (z = alpha = beta) in ``deltas``.
    n : int
        Grid poses.
    title : str
        The figures' title (the robot, the source file, the feasible count).
    verdict : np.ndarray of int, shape (N,), optional
        Each pose's verdict (1 feasible, 0 undecided, -1 proven infeasible): the slices then
        mark the poses feasible only between grid Deltas and the undecided ones, with a
        legend of the three verdicts.
    meanwhile : callable, optional
        Called once in this process, before the volume figure.
    """
    folder = Path(folder)

    def slices(into: Path) -> None:
        _plot_slices(into, grid, feasible, margin_best, title, verdict)

    child = forked.start(slices)
    try:
        if meanwhile is not None:
            meanwhile()
        _plot_volume(folder, feasible, deltas, per_delta, diag, n, title, verdict)
    except BaseException:
        if child is not None:
            child.cancel()
        raise
    if child is None or child.collect(folder) is None:  # no child, or it failed
        slices(folder)


def _plot_slices(folder: Path, grid, feasible, margin_best, title: str, verdict) -> None:
    """``workspace_slices.png``: the best margin over x-y at up to :data:`_MAX_SLICES`
    values of z (:func:`plot_workspace`'s parameters)."""
    from matplotlib import colormaps
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.colors import ListedColormap
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    viridis = colormaps["viridis"]

    shape = grid.shape
    xs, ys, zs = (np.asarray(a) for a in grid.axes[:3])
    # z slices of the best margin over x-y (the first value of any angle axis on the grid)
    m = np.asarray(margin_best, dtype=float).reshape(shape)[(..., *([0] * 3))]
    f = np.asarray(feasible).reshape(shape)[(..., *([0] * 3))]
    v = None if verdict is None else np.asarray(verdict).reshape(shape)[(..., *([0] * 3))]
    picks = np.unique(np.linspace(0, len(zs) - 1, min(_MAX_SLICES, len(zs))).round().astype(int))
    cols = min(3, len(picks))
    rows = int(np.ceil(len(picks) / cols))
    legend = v is not None
    # a fixed layout in inches (matplotlib's constrained layout measured every tick label
    # again: half of the figure's 1 s); the slices share their axes, labelled at the edges
    fig = Figure(figsize=(_SIDE_IN * cols + _LEFT_IN + _RIGHT_IN, _slices_height(rows, legend)))
    FigureCanvasAgg(fig)
    _place(fig, rows, cols, legend)
    axes = fig.subplots(rows, cols, sharex=True, sharey=True, squeeze=False).ravel()
    lim = max(float(np.nanmax(np.abs(m))), 1e-9)
    im = None
    for i, ax in enumerate(axes):
        if i >= len(picks):
            ax.set_visible(False)
            continue
        kz = picks[i]
        img = np.where(f[:, :, kz], m[:, :, kz], np.nan).T
        ext = [
            xs[0],
            xs[-1] if len(xs) > 1 else xs[0] + 1,
            ys[0],
            ys[-1] if len(ys) > 1 else ys[0] + 1,
        ]
        im = ax.imshow(
            img, origin="lower", extent=ext, aspect="auto", cmap="viridis", vmin=0, vmax=lim
        )
        if v is not None:  # 1: feasible only between grid Deltas, 0: undecided
            marks = np.where(f[:, :, kz], np.nan, np.where(v[:, :, kz] == 1, 1.0, np.nan))
            marks = np.where(v[:, :, kz] == 0, 0.0, marks).T
            ax.imshow(
                marks,
                origin="lower",
                extent=ext,
                aspect="auto",
                cmap=ListedColormap([_UNDECIDED, _BETWEEN]),
                vmin=0,
                vmax=1,
            )
        ax.set_title(f"z = {zs[kz]:.4g} mm")
        # the x label under the lowest slice of each column, the y label left of each row
        if i + cols >= len(picks):
            ax.set_xlabel("x (mm)")
            ax.xaxis.set_tick_params(labelbottom=True)
        if i % cols == 0:
            ax.set_ylabel("y (mm)")
        else:
            ax.yaxis.set_tick_params(labelleft=False)
        if i + cols < len(picks):
            ax.xaxis.set_tick_params(labelbottom=False)
    if im is not None:
        blank = "blank: proven infeasible" if v is not None else "blank: no Delta works"
        top = axes[0].get_position()
        low = axes[min(len(axes), (rows - 1) * cols + 1) - 1].get_position()
        bar = fig.add_axes(
            (
                1 - (_RIGHT_IN - 0.2) / fig.get_figwidth(),
                low.y0,
                0.22 / fig.get_figwidth(),
                top.y1 - low.y0,
            )
        )
        fig.colorbar(im, cax=bar, label=f"best normalised margin ({blank})")
    if legend:
        fig.legend(
            handles=[
                Patch(color=viridis(0.6), label="feasible at a grid Delta (margin)"),
                Patch(color=_BETWEEN, label="feasible only between grid Deltas (proven)"),
                Patch(color=_UNDECIDED, label="undecided (proof budget)"),
                Patch(facecolor="white", edgecolor="0.5", label="infeasible (proven)"),
            ],
            loc="lower center",
            ncols=4,
            fontsize=8,
            frameon=True,
        )
    if title:
        fig.suptitle(f"{title}: best margin over x-y at each z", y=1 - 0.12 / fig.get_figheight())
    _save(fig, folder / "workspace_slices.png")


def _plot_volume(folder: Path, feasible, deltas, per_delta, diag, n, title: str, verdict) -> None:
    """``workspace_volume.png``: the fraction of the grid singularity-free at each scalar
    Delta, and with some Delta (:func:`plot_workspace`'s parameters)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    # the volume fraction reachable at each scalar Delta, and with any Delta of the grid
    fig = Figure(figsize=(6, 3.8), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    d = deltas[diag, 0]
    ax.plot(d, per_delta[diag] / n, "o-", label="at this scalar Delta")
    any_frac = float(np.mean(feasible))
    label = "with some Delta of the grid" + (" (per freedom)" if len(deltas) != len(diag) else "")
    ax.axhline(any_frac, color="k", ls="--", label=f"{label}: {any_frac:.1%}")
    if verdict is not None:
        proven = float(np.mean(np.asarray(verdict) == 1))
        ax.axhline(proven, color="C1", ls=":", label=f"feasible (verdict): {proven:.1%}")
    ax.set_xlabel("Delta")
    ax.set_ylabel("fraction of the grid singularity-free")
    ax.set_ylim(0, 1.02)
    ax.legend(loc="best", fontsize=8)
    if title:
        ax.set_title(title, fontsize=9)
    _save(fig, folder / "workspace_volume.png")


def _slices_height(rows: int, legend: bool) -> float:
    """The slices figure's height, inches."""
    return (
        _TITLE_IN
        + rows * _HIGH_IN
        + (rows - 1) * _GAP_Y_IN
        + _BOTTOM_IN
        + (_LEGEND_IN if legend else 0.0)
    )


def _place(fig, rows: int, cols: int, legend: bool) -> None:
    """The slices' margins and gaps as fractions of the figure (:data:`_SIDE_IN` ...)."""
    w, h = fig.get_figwidth(), fig.get_figheight()
    bottom = _BOTTOM_IN + (_LEGEND_IN if legend else 0.0)
    fig.subplots_adjust(
        left=_LEFT_IN / w,
        right=1 - _RIGHT_IN / w,
        bottom=bottom / h,
        top=1 - _TITLE_IN / h,
        wspace=_GAP_X_IN / _SIDE_IN,
        hspace=_GAP_Y_IN / _HIGH_IN,
    )


def _save(fig, target: Path) -> None:
    tmp = target.with_name(f".{target.name}.tmp.png")
    # zlib level 1: the 10^6-pose map's slices in 0.27-0.29 s against 0.35-0.5 s at the
    # default 6, the file 358 kB against 289 kB
    fig.savefig(tmp, dpi=90, pil_kwargs={"compress_level": 1})
    replace_atomic(tmp, target)
