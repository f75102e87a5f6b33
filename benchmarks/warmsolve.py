"""Warm solve: the paper's whole ``hybrid-opt solve`` (plan, prove, time, write, draw) with a
filled kernel cache, as processes, against the same solve by a base commit, pair by pair.

The base is :data:`BASE_COMMIT`, extracted from the checkout's git history with ``git archive``
into a temporary folder (the checkout itself is left as it is) and run from there; without a
checkout or git (an installed copy of the benchmarks) the median is held against the base's
stored figure, :data:`REFERENCE_WALL_S`. Both commands solve the same problem file into
folders of their own, share one kernel cache (``HYBRID_OPT_COMPILE=now``, filled by one solve
of each first, not timed) and run in turn, base then current, so that a drift of the machine's
speed falls on both; the ratio of each pair is taken and its median reported against
:data:`TARGET`. ``--quick``: two pairs; full sizes: five.
"""

from __future__ import annotations

import os
import resource
import shutil
import subprocess
import sys
import tarfile
import tempfile
import time
from functools import partial
from pathlib import Path

import numpy as np

__all__ = [
    "BASE_COMMIT",
    "REFERENCE_WALL_S",
    "TARGET",
    "bench_warmsolve",
    "paired_runs",
    "tree_command",
]

#: the largest current / base ratio of the warm solve's wall time accepted
TARGET = 0.7
#: the commit the ratio is taken against
BASE_COMMIT = "f88d89b"
#: the base's warm solve of the paper's example on a 2-core machine (s, wall, median of 5
#: paired runs): the figure held against when the base cannot be extracted
REFERENCE_WALL_S = 2.2
#: one solve may take this long before the bench gives up on it (s)
SOLVE_TIMEOUT_S = 300


def _extract_base(into: Path) -> Path | None:
    """The base commit's tree in ``into`` (``git archive``), or None without a checkout,
    git or the commit."""
    root = Path(__file__).resolve().parent.parent
    if not (root / ".git").exists() or shutil.which("git") is None:
        return None
    try:
        proc = subprocess.run(
            ["git", "-C", str(root), "archive", "--format=tar", BASE_COMMIT],
            capture_output=True,
            check=True,
            timeout=120,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    tree = into / "base"
    tree.mkdir()
    with tempfile.TemporaryFile() as fh:
        fh.write(proc.stdout)
        fh.seek(0)
        with tarfile.open(fileobj=fh) as tar:
            if hasattr(tarfile, "data_filter"):  # Python 3.11.4 on
                tar.extractall(tree, filter="data")
            else:
                tar.extractall(tree)  # the checkout's own history
    return tree if (tree / "hybrid_opt" / "__init__.py").is_file() else None


def tree_command(tree: Path | None, cli: list[str], out: Path) -> tuple[list[str], dict, Path]:
    """``hybrid-opt <cli> --out <out>``'s arguments, environment and working folder:
    ``tree``'s package (its folder first on the path, and the working folder) or, with None,
    the installed one."""
    args = [sys.executable, "-m", "hybrid_opt.cli", *cli, "--out", str(out)]
    env = dict(os.environ)
    if tree is None:
        env.pop("PYTHONPATH", None)
        return args, env, out.parent
    env["PYTHONPATH"] = str(tree)
    return args, env, tree


def _package(env: dict, cwd: Path) -> str:
    """The ``hybrid_opt/__init__.py`` a process with ``env`` in ``cwd`` imports."""
    code = "import hybrid_opt; print(hybrid_opt.__file__)"
    proc = subprocess.run(
        [sys.executable, "-c", code], env=env, cwd=cwd, capture_output=True, text=True
    )
    return proc.stdout.strip()


def _compile_bytecode(package: Path, env: dict) -> None:
    """Write the bytecode of ``package``'s modules, as ``pip install`` does: with
    ``PYTHONDONTWRITEBYTECODE`` set and none written, every solve would compile its sources
    again (the current tree has more of them than the base). A folder that cannot be written
    is left as it is."""
    subprocess.run(
        [sys.executable, "-m", "compileall", "-q", str(package)],
        env=env,
        capture_output=True,
        check=False,
        timeout=SOLVE_TIMEOUT_S,
    )


def _timed(args: list[str], env: dict, cwd: Path) -> tuple[float, float, int]:
    """One process: (wall s, CPU s of it and every child it waited for, exit code)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(
        args, env=env, cwd=cwd, capture_output=True, check=False, timeout=SOLVE_TIMEOUT_S
    )
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime
    return wall, cpu, proc.returncode


def paired_runs(command, pairs: int) -> tuple[dict, dict]:
    """Run the current tree's and the base's command in turn, ``pairs`` times, after one
    untimed run of each (bytecode, the shared kernel cache, imports), in a temporary folder
    with a kernel cache of its own (``HYBRID_OPT_COMPILE=now``).

    Parameters
    ----------
    command : callable
        ``(tree, out) -> (args, env, cwd)``: the command of a tree (None: the installed
        package) writing into the folder ``out``.
    pairs : int

    Returns
    -------
    runs : dict
        ``label -> (args, env, cwd, package)`` of the trees run (``current``, and ``base``
        where it could be extracted and is the package imported).
    rows : dict
        ``label -> [(wall s, CPU s, exit code), ...]``.
    """
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        shared = {"HYBRID_OPT_CACHE": str(tmp / "cache"), "HYBRID_OPT_COMPILE": "now"}
        runs = {}
        for label, tree in (("current", None), ("base", _extract_base(tmp))):
            if label == "base" and tree is None:
                continue
            args, env, cwd = command(tree, out=tmp / f"out_{label}")
            env.update(shared)
            package = _package(env, cwd)
            if tree is not None and not package.startswith(str(tree)):
                print(f"  the base's package is not the one imported ({package}): not run")
                continue
            runs[label] = (args, env, cwd, package)
        for args, env, cwd, package in runs.values():  # bytecode, the cache, imports once
            _compile_bytecode(Path(package).parent, env)
            _timed(args, env, cwd)
        rows: dict[str, list[tuple[float, float, int]]] = {label: [] for label in runs}
        for _ in range(pairs):
            for label in ("base", "current"):
                if label in runs:
                    args, env, cwd, _ = runs[label]
                    rows[label].append(_timed(args, env, cwd))
    return runs, rows


def bench_warmsolve(problems: Path, quick: bool = False) -> dict:
    """Print and return the current and base warm solves of the paper's example (wall and
    CPU s, medians), the median of the pairs' wall ratios and the verdict against
    :data:`TARGET`."""
    pairs = 2 if quick else 5
    problem = (problems / "paper.yaml").resolve()
    print(f"warmsolve: solve paper.yaml, warm kernel cache, against {BASE_COMMIT} ({pairs} pairs)")
    runs, rows = paired_runs(partial(tree_command, cli=["solve", str(problem)]), pairs)
    cur = np.asarray([r[:2] for r in rows["current"]])
    out: dict = {
        "current_wall_s": float(np.median(cur[:, 0])),
        "current_cpu_s": float(np.median(cur[:, 1])),
        "current_package": runs["current"][3],
    }
    if "base" in rows:
        base = np.asarray([r[:2] for r in rows["base"]])
        ratio = float(np.median(cur[:, 0] / base[:, 0]))
        cpu_ratio = float(np.median(cur[:, 1] / base[:, 1]))
        out.update(
            base_wall_s=float(np.median(base[:, 0])),
            base_cpu_s=float(np.median(base[:, 1])),
            base_package=runs["base"][3],
            ratio=ratio,
            cpu_ratio=cpu_ratio,
            against="base commit",
        )
        versus = (
            f"base {BASE_COMMIT} {out['base_wall_s']:.2f} s wall, {out['base_cpu_s']:.2f} s "
            f"CPU (medians); wall x{ratio:.2f}, CPU x{cpu_ratio:.2f} pair by pair"
        )
    else:
        ratio = out["current_wall_s"] / REFERENCE_WALL_S
        out.update(ratio=ratio, against="stored reference")
        versus = (
            f"the base's stored figure {REFERENCE_WALL_S:g} s (no checkout to extract "
            f"{BASE_COMMIT} from): x{ratio:.2f}"
        )
    failed = {k: sorted({r[2] for r in v} - {0}) for k, v in rows.items()}
    failed = {k: v for k, v in failed.items() if v}
    if failed:  # a solve that ended in an error is no figure of the solve
        print(f"  exit codes other than 0: {failed}")
    verdict = "met" if ratio <= TARGET and not failed else "NOT met"
    out["met"] = verdict == "met"
    print(
        f"  solve paper.yaml, warm cache: current {out['current_wall_s']:.2f} s wall, "
        f"{out['current_cpu_s']:.2f} s CPU; {versus}: {verdict} (target <= {TARGET:g}x)"
    )
    return out
