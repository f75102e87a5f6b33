"""Workspace map: ``hybrid-opt workspace`` of the default robot over 10^6 poses x 21 Deltas
(files and figures included) with a filled kernel cache, as processes, against the same map by
the base commit, pair by pair (target: at most :data:`TARGET` of the base's wall time).

The base is extracted and run as :mod:`hybrid_opt_bench.warmsolve` does (the same commit and
helpers). The base's map is sampled only; the current one also proves every pose's verdict
and its Delta intervals, so the ratio holds the proofs against nothing. ``--quick``: 41 x 41
x 21 poses (35,301), two pairs; full size: 101 x 101 x 98 (999,698), two pairs.
"""

from __future__ import annotations

from functools import partial
from pathlib import Path

import numpy as np

from hybrid_opt_bench.warmsolve import BASE_COMMIT, paired_runs, tree_command

__all__ = ["GRID", "QUICK_GRID", "TARGET", "bench_workspacemap"]

#: the largest current / base ratio of the map's wall time accepted
TARGET = 0.3
GRID = ("x=-150:150:101", "y=-150:150:101", "z=0:150:98")
QUICK_GRID = ("x=-150:150:41", "y=-150:150:41", "z=0:150:21")


def bench_workspacemap(problems: Path, quick: bool = False) -> dict:
    """Print and return the current and base maps' wall and CPU times (medians), the median
    of the pairs' wall ratios and the verdict against :data:`TARGET` (without a checkout to
    extract the base from: the current times alone, no verdict)."""
    grid = QUICK_GRID if quick else GRID
    pairs = 2
    robot = (problems / "robots" / "default.yaml").resolve()
    print(f"workspacemap: workspace {' '.join(grid)}, warm cache, against {BASE_COMMIT}")
    cli = ["workspace", str(robot), "--grid", *grid]
    _, rows = paired_runs(partial(tree_command, cli=cli), pairs)
    cur = np.asarray([r[:2] for r in rows["current"]])
    out: dict = {"current_wall_s": float(np.median(cur[:, 0])), "met": False}
    failed = sorted({r[2] for v in rows.values() for r in v} - {0})
    if "base" not in rows:
        print(f"  current {out['current_wall_s']:.2f} s wall; no base to compare: no verdict")
        return out
    base = np.asarray([r[:2] for r in rows["base"]])
    ratio = float(np.median(cur[:, 0] / base[:, 0]))
    out.update(base_wall_s=float(np.median(base[:, 0])), ratio=ratio)
    if failed:
        print(f"  exit codes other than 0: {failed}")
    out["met"] = ratio <= TARGET and not failed
    print(
        f"  current {out['current_wall_s']:.2f} s wall, {np.median(cur[:, 1]):.2f} s CPU; "
        f"base {BASE_COMMIT} {out['base_wall_s']:.2f} s wall, {np.median(base[:, 1]):.2f} s "
        f"CPU: x{ratio:.2f} pair by pair: {'met' if out['met'] else 'NOT met'} "
        f"(target <= {TARGET:g}x; the base proves nothing)"
    )
    return out
