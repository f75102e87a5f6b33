"""A task through the Python API: the square pass of problems/task_square.yaml (two
pass-through corners, a dwell), planned segment by segment, certified and timed as one
motion, with the files and figures written.

    python examples/task_example.py --out out/task-api
"""

from __future__ import annotations

import argparse
from pathlib import Path

from hybrid_opt.problem import load_task
from hybrid_opt.runs import run_task

HERE = Path(__file__).resolve().parent


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out/task-api")
    args = parser.parse_args()

    task = load_task(HERE.parent / "problems" / "task_square.yaml")
    outcome = run_task(task, ["greedy", "optimal"], out=args.out)
    for method in outcome.methods:
        s = outcome.summary(method)
        print(
            f"{method:8s} {s['status']:10s} {len(s['segments'])} segments, min stroke margin "
            f"{s['min_stroke_margin']:6.3f} mm, duration {s['duration_s']:.3f} s "
            f"(dwells {s['dwell_s']:.1f} s)"
        )
    return 0 if all(outcome.certified(m) for m in outcome.methods) else 3


if __name__ == "__main__":
    raise SystemExit(main())
