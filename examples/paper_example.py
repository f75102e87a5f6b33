"""The paper's example through the Python API: plan with the greedy and the optimal planner,
certify, time with TOPP-RA and write the files and figures (one call of the pipeline).

    python examples/paper_example.py --out out/paper-api
"""

from __future__ import annotations

import argparse
from pathlib import Path

import hybrid_opt as ho

HERE = Path(__file__).resolve().parent


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out/paper-api")
    args = parser.parse_args()

    problem = ho.load_problem(HERE.parent / "problems" / "paper.yaml")
    outcome = ho.run(problem, ["greedy", "optimal"], out=args.out)
    for method, r in outcome.runs.items():
        m = r.summary()
        print(
            f"{method:8s} {r.result.status:10s} min stroke margin {m['min_stroke_margin']:7.3f} mm"
            f"  duration {m['duration_s']:.3f} s (naive {m['duration_naive_s']:.3f} s)"
        )
    return 0 if all(r.certified for r in outcome.results.values()) else 3


if __name__ == "__main__":
    raise SystemExit(main())
