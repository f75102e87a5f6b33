"""Benchmarks of the issues' speed targets (``hybrid-opt bench``); not tests, not the library.

Installed with hybrid_opt as the package ``hybrid_opt_bench`` (this folder), with a copy of
the problem suite; the library never imports it. Figures are reported as ratios measured in
one run, with the absolute numbers beside them: the machine is shared and noisy.
"""

from __future__ import annotations

import os
from pathlib import Path

from hybrid_opt.errors import InputError

__all__ = ["problems_dir", "run_bench"]

_HERE = Path(__file__).resolve().parent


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
    """Run the benchmarks ``args.which`` names (``hybrid-opt bench``); returns 0."""
    from hybrid_opt_bench.certify import bench_certify
    from hybrid_opt_bench.kinematics import bench_kinematics, report_kinematics
    from hybrid_opt_bench.optimal import bench_optimal
    from hybrid_opt_bench.timing import bench_timing

    problems = problems_dir(getattr(args, "problems", None))
    which = args.which
    threads = os.environ.get("OMP_NUM_THREADS", "unset")
    print(f"(OMP_NUM_THREADS={threads}; run with OMP_NUM_THREADS=1 for one core)")
    if which in ("kinematics", "all"):
        report_kinematics(bench_kinematics(problems, args.quick))
    if which in ("certify", "all"):
        bench_certify(problems, args.quick)
    if which in ("optimal", "all"):
        bench_optimal(problems, args.quick)
    if which in ("timing", "all"):
        bench_timing(problems, args.quick)
    if which in ("forces", "all"):
        from hybrid_opt_bench.forces import bench_forces

        bench_forces(problems, args.quick)
    if which in ("joints", "all"):
        from hybrid_opt_bench.joints import bench_joints

        bench_joints(problems, args.quick)
    if which in ("jerk", "all"):
        from hybrid_opt_bench.jerk import bench_jerk

        bench_jerk(problems, args.quick)
    if which in ("speed", "all"):
        from hybrid_opt_bench.speed import bench_speed

        bench_speed(problems, args.quick)
    if which in ("batch", "all"):
        from hybrid_opt_bench.batch import bench_batch, bench_workspace

        bench_workspace(problems, args.quick)
        bench_batch(problems, args.quick)
    return 0
