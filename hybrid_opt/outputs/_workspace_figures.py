"""Figures of a workspace map (PNG, matplotlib's Agg canvas), imported only to draw."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hybrid_opt._runtime.atomic import replace_atomic

__all__ = ["plot_workspace"]

_MAX_SLICES = 6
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
) -> None:
    """Write ``workspace_slices.png`` and ``workspace_volume.png`` into ``folder``.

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
    """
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
    fig = Figure(figsize=(4.2 * cols, 3.6 * rows), layout="constrained")
    FigureCanvasAgg(fig)
    lim = max(float(np.nanmax(np.abs(m))), 1e-9)
    im = None
    for i, kz in enumerate(picks):
        ax = fig.add_subplot(rows, cols, i + 1)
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
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("y (mm)")
    if im is not None:
        blank = "blank: proven infeasible" if v is not None else "blank: no Delta works"
        fig.colorbar(im, ax=fig.axes, label=f"best normalised margin ({blank})")
    if v is not None:
        fig.legend(
            handles=[
                Patch(color=viridis(0.6), label="feasible at a grid Delta (margin)"),
                Patch(color=_BETWEEN, label="feasible only between grid Deltas (proven)"),
                Patch(color=_UNDECIDED, label="undecided (proof budget)"),
                Patch(facecolor="white", edgecolor="0.5", label="infeasible (proven)"),
            ],
            loc="outside lower center",
            ncols=4,
            fontsize=8,
        )
    if title:
        fig.suptitle(f"{title}: best margin over x-y at each z")
    _save(fig, folder / "workspace_slices.png")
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


def _save(fig, target: Path) -> None:
    tmp = target.with_name(f".{target.name}.tmp.png")
    fig.savefig(tmp, dpi=90)
    replace_atomic(tmp, target)
