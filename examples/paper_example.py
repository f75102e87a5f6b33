"""The paper's example through the Python API: plan with the greedy and the optimal planner,
certify, time with TOPP-RA and write the files and figures.

    python examples/paper_example.py --out out/paper-api
"""

from __future__ import annotations

import argparse
from pathlib import Path

import hybrid_opt as ho
from hybrid_opt.output import write_path_csv, write_summary
from hybrid_opt.planners.greedy import plan_greedy
from hybrid_opt.planners.optimal import plan_optimal
from hybrid_opt.plotting import plot_results
from hybrid_opt.timing import profile_results, write_profile_csv

HERE = Path(__file__).resolve().parent


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out/paper-api")
    args = parser.parse_args()
    out = Path(args.out)

    problem = ho.load_problem(HERE.parent / "problems" / "paper.yaml")
    results = {"greedy": plan_greedy(problem), "optimal": plan_optimal(problem)}
    metrics = {m: r.metrics(problem) for m, r in results.items()}
    profiles = profile_results(problem, results, metrics)
    for m, r in results.items():
        write_path_csv(out, problem, r.path)
        print(
            f"{m:8s} {r.status:10s} min stroke margin {metrics[m]['min_stroke_margin']:7.3f} mm"
            f"  duration {metrics[m]['duration_s']:.3f} s (naive "
            f"{metrics[m]['duration_naive_s']:.3f} s)"
        )
    for m, prof in profiles.items():
        write_profile_csv(out, m, prof)
    write_summary(out, problem.name, metrics)
    plot_results(out, problem, results, profiles)
    return 0 if all(r.certified for r in results.values()) else 3


if __name__ == "__main__":
    raise SystemExit(main())
