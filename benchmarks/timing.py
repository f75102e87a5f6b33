"""TOPP-RA on one path, and ``hybrid-opt solve`` of the paper's example end to end."""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

__all__ = ["bench_timing"]


def bench_timing(problems: Path, quick: bool = False) -> dict:
    """TOPP-RA time for one nine-actuator path at 200 grid points, and ``solve --method all``
    on the paper's example end to end (whole processes)."""
    from hybrid_opt.planners._optimal import plan_optimal
    from hybrid_opt.problem._loading import load_problem
    from hybrid_opt.runs._pipeline import timing_path
    from hybrid_opt.timing._time_optimal import time_optimal_profile

    problem = load_problem(problems / "paper.yaml")
    res = plan_optimal(problem)
    path, _ = timing_path(problem, res)
    best = np.inf
    for _ in range(3 if quick else 10):
        prof = time_optimal_profile(problem, path, grid_points=200)
        best = min(best, prof.toppra_time_s)
    print(
        f"TOPP-RA, one path of 9 actuators at 200 grid points: {best * 1e3:.1f} ms "
        f"(target < 50 ms: {best / 0.05:.2f} of it); duration {prof.duration_s:.3f} s"
    )
    if quick:  # a smoke run (CI): no end-to-end subprocesses
        return {"toppra_s": best}
    paper = str(problems / "paper.yaml")

    def run(*cmd: str) -> float:
        t0 = time.perf_counter()
        subprocess.run([sys.executable, *cmd], check=False, capture_output=True)
        return time.perf_counter() - t0

    with tempfile.TemporaryDirectory() as tmp:
        end_to_end = run("-m", "hybrid_opt.cli", "solve", paper, "--out", tmp)
        no_plots = run("-m", "hybrid_opt.cli", "solve", paper, "--out", tmp, "--no-plots")
        no_timing = run(
            "-m", "hybrid_opt.cli", "solve", paper, "--out", tmp, "--no-timing", "--no-plots"
        )
    imports = run(
        "-c",
        "import hybrid_opt.cli, hybrid_opt.timing._time_optimal, hybrid_opt.outputs._figures, "
        "hybrid_opt.outputs._figure_draw, "
        "hybrid_opt.planners._optimal",
    )
    print(
        f"`hybrid-opt solve problems/paper.yaml` end to end (nominal, greedy, optimal, "
        f"optimal_fast, profiles, plots): {end_to_end:.2f} s; without plots {no_plots:.2f} s; "
        f"planning only {no_timing:.2f} s; interpreter start-up and imports {imports:.2f} s"
    )
    return {
        "toppra_s": best,
        "end_to_end_s": end_to_end,
        "no_plots_s": no_plots,
        "planning_only_s": no_timing,
        "imports_s": imports,
    }
