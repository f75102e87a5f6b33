"""Benchmarks of the project's speed targets (``hybrid-opt bench``); not tests, not the
library.

Installed with hybrid_opt as the package ``hybrid_opt_bench`` (this folder), with a copy of
the problem suite; the library never imports it. Figures are reported as ratios measured in
one run, with the absolute numbers beside them: the machine is shared and noisy.
"""

from __future__ import annotations

import importlib
import os
from pathlib import Path

from hybrid_opt.errors import InputError

__all__ = ["BENCHMARKS", "bench_plan", "problems_dir", "run_bench"]

_HERE = Path(__file__).resolve().parent

#: the benchmarks, in the order ``all`` runs them
BENCHMARKS = (
    "kinematics",
    "certify",
    "optimal",
    "timing",
    "forces",
    "joints",
    "jerk",
    "speed",
    "coldstart",
    "warmsolve",
    "workspacemap",
    "batch",
)


def bench_plan(which: str | None, quick: bool) -> tuple[tuple[str, ...], bool, str]:
    """What ``hybrid-opt bench [which] [--quick]`` runs: the benchmarks, whether at quick
    sizes, and the line that says so (the first line ``bench`` prints).

    Parameters
    ----------
    which : str or None
        A name of :data:`BENCHMARKS`, ``all``, or None (none given: every benchmark at
        quick sizes).
    quick : bool
        ``--quick``.

    Raises
    ------
    InputError
        An unknown name.
    """
    if which is None:
        which, quick = "all", True
        head = "bench: every benchmark at quick sizes (name one, or all, for full sizes)"
    else:
        head = ""
    if which != "all" and which not in BENCHMARKS:
        known = ", ".join([*BENCHMARKS, "all"])
        raise InputError(f"bench: unknown benchmark {which!r} (known: {known})")
    names = BENCHMARKS if which == "all" else (which,)
    sizes = "quick" if quick else "full"
    head = head or f"bench: {', '.join(names)} at {sizes} sizes"
    return names, quick, head


def problems_dir(given: str | None = None) -> Path:
    """The folder of the problem suite: ``given``, else the copy installed with the
    benchmarks, else the checkout's ``problems/`` (an editable install).

    Raises
    ------
    InputError
        No such folder, or it lacks ``paper.yaml``.
    """
    candidates = [Path(given)] if given else [_HERE / "problems", _HERE.parent / "problems"]
    for folder in candidates:
        if (folder / "paper.yaml").is_file() and (folder / "robots" / "default.yaml").is_file():
            return folder
    raise InputError(
        "--problems: no problem suite (paper.yaml, robots/default.yaml) in "
        + " or ".join(str(c) for c in candidates)
    )


def run_bench(args) -> int:
    """Run what ``args.which`` and ``args.quick`` ask for (:func:`bench_plan`;
    ``hybrid-opt bench``); returns 0."""
    names, quick, head = bench_plan(args.which, args.quick)
    problems = problems_dir(getattr(args, "problems", None))
    # steady-state speed: the kernels compiled in this process when the cache lacks them
    # (the cold start is measured by its own benchmark, in fresh processes and caches)
    os.environ.setdefault("HYBRID_OPT_COMPILE", "now")
    print(head)
    threads = os.environ.get("OMP_NUM_THREADS", "unset")
    print(f"(OMP_NUM_THREADS={threads}; run with OMP_NUM_THREADS=1 for one core)")
    for name in names:
        _RUNNERS[name](problems, quick)
    return 0


def _kinematics(problems: Path, quick: bool) -> None:
    from hybrid_opt_bench.kinematics import bench_kinematics, report_kinematics

    report_kinematics(bench_kinematics(problems, quick))


def _batch(problems: Path, quick: bool) -> None:
    from hybrid_opt_bench.batch import bench_batch, bench_workspace

    bench_workspace(problems, quick)
    bench_batch(problems, quick)


def _module_bench(name: str):
    """The runner ``bench_<name>(problems, quick)`` of module ``hybrid_opt_bench.<name>``."""

    def runner(problems: Path, quick: bool) -> None:
        module = importlib.import_module(f"hybrid_opt_bench.{name}")
        getattr(module, f"bench_{name}")(problems, quick)

    return runner


_RUNNERS = {name: _module_bench(name) for name in BENCHMARKS if name not in ("kinematics", "batch")}
_RUNNERS.update(kinematics=_kinematics, batch=_batch)
