"""Cold start: a whole ``hybrid-opt solve`` with an empty kernel cache against the same solve
with the cache filled, as processes, pair by pair.

Each pair takes a fresh cache folder: the cold solve (the default background compiles: the
command runs on CasADi's virtual machine while a detached process fills the cache), then,
once the background compiles are done (not timed: they must not share the processors with
the warm solve), the warm solve from the filled cache. The ratio of each pair is taken and
the median reported against the target. ``--quick``: the paper's problem, one pair; full
sizes: every problem of the suite, three pairs each. A control pair (the paper's warm solve
twice) shows how far one pair moves on the machine with nothing to compile.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

__all__ = ["TARGET", "bench_coldstart"]

#: the largest cold / warm ratio of a first solve accepted
TARGET = 1.3
#: how long the background compiles of one cold solve may take before the bench gives up (s)
WAIT_S = 300


def _solve(problem: Path, out: Path, cache: Path) -> float:
    """Wall time (s) of one ``solve`` process with ``cache`` as its kernel cache."""
    env = {**os.environ, "HYBRID_OPT_CACHE": str(cache), "HYBRID_OPT_COMPILE": "background"}
    args = [sys.executable, "-m", "hybrid_opt", "solve", str(problem), "--out", str(out)]
    t0 = time.perf_counter()
    # a session of its own, as a terminal's command has: its compiles start when it ends
    done = subprocess.run(
        args, env=env, capture_output=True, text=True, check=False, start_new_session=True
    )
    elapsed = time.perf_counter() - t0
    # a solve that failed would be timed as a fast one; not certified (3) and not timed (4)
    # are results (the suite's infeasible problems)
    if done.returncode not in (0, 3, 4):
        tail = (done.stderr or done.stdout).strip().splitlines()[-1:]
        raise RuntimeError(f"solve {problem.name} exited {done.returncode}: {' '.join(tail)}")
    return elapsed


def _wait(cache: Path) -> float:
    """Wait until the cache folder has no background compile left; returns the time (s)."""
    from hybrid_opt._runtime.kernel_cache import pending_jobs

    t0 = time.perf_counter()
    while pending_jobs(cache):
        if time.perf_counter() - t0 > WAIT_S:
            raise RuntimeError(f"background compiles in {cache} still running after {WAIT_S} s")
        time.sleep(0.2)
    return time.perf_counter() - t0


def bench_coldstart(problems: Path, quick: bool = False) -> dict:
    """Print and return, per problem, the cold and warm solve times (s, medians) and the
    median of the pairs' ratios, against :data:`TARGET`."""
    files = [problems / "paper.yaml"]
    if not quick:
        files += sorted(p for p in problems.glob("*.yaml") if p.name != "paper.yaml")
    pairs = 1 if quick else 3
    print(f"coldstart: solve with an empty kernel cache against a filled one ({pairs} pair(s))")
    from hybrid_opt._runtime.kernel_cache import quick_compiler

    quick_cc = quick_compiler()
    print(
        f"  the quick compiler: {quick_cc} (builds a missing library in the command)"
        if quick_cc
        else "  no quick compiler (tcc, HYBRID_OPT_QUICK_CC): the first solve runs on "
        "CasADi's virtual machine"
    )
    out: dict[str, dict] = {"quick_compiler": {"path": quick_cc}}
    worst = 0.0
    noise = None
    for problem in files:
        cold, warm, waits = [], [], []
        for _ in range(pairs):
            with tempfile.TemporaryDirectory() as tmp:
                cache = Path(tmp) / "cache"
                cold.append(_solve(problem, Path(tmp) / "cold", cache))
                waits.append(_wait(cache))
                warm.append(_solve(problem, Path(tmp) / "warm", cache))
                if noise is None:  # the control: the same warm solve again, as a pair
                    noise = _solve(problem, Path(tmp) / "again", cache) / warm[-1]
        ratio = float(np.median(np.asarray(cold) / np.asarray(warm)))
        worst = max(worst, ratio)
        out[problem.name] = {
            "cold_s": float(np.median(cold)),
            "warm_s": float(np.median(warm)),
            "ratio": ratio,
            "background_wait_s": float(np.median(waits)),
        }
        verdict = "met" if ratio <= TARGET else "NOT met"
        print(
            f"  {problem.name}: cold {np.median(cold):.2f} s, warm {np.median(warm):.2f} s: "
            f"x{ratio:.2f} ({verdict}, target <= {TARGET:g}x); the background compiles "
            f"finished {np.median(waits):.1f} s after the cold solve"
        )
    print(
        f"  control: {files[0].name} warm twice, as one pair: x{noise:.2f} (what one pair moves "
        "on this machine with nothing to compile)"
    )
    out["control"] = {"ratio": noise}
    verdict = "met" if worst <= TARGET else "NOT met"
    print(f"  coldstart: worst ratio x{worst:.2f}: {verdict} (target <= {TARGET:g}x)")
    return out
