"""Figures of a workspace map (PNG, matplotlib's Agg canvas), imported only to draw."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hybrid_opt._runtime.atomic import replace_atomic

__all__ = ["plot_workspace"]

_MAX_SLICES = 6


def plot_workspace(
    folder: Path, grid, feasible, margin_best, deltas, per_delta, diag, n, title: str = ""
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
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    shape = grid.shape
    xs, ys, zs = (np.asarray(a) for a in grid.axes[:3])
    # z slices of the best margin over x-y (the first value of any angle axis on the grid)
    m = np.asarray(margin_best, dtype=float).reshape(shape)[(..., *([0] * 3))]
    f = np.asarray(feasible).reshape(shape)[(..., *([0] * 3))]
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
        ax.set_title(f"z = {zs[kz]:.4g} mm")
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("y (mm)")
    if im is not None:
        fig.colorbar(im, ax=fig.axes, label="best normalised margin (blank: no Delta works)")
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
