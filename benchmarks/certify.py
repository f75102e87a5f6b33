"""Certification of the paper's optimal path: the interval proof against the dense check."""

from __future__ import annotations

from pathlib import Path

from hybrid_opt_bench.kinematics import best_of

__all__ = ["bench_certify"]


def bench_certify(problems: Path, quick: bool = False) -> dict:
    """The proof for every u of the paper's optimal path (101 samples, 1000 intervals) and the
    dense check of the same path at 10x the samples, best of N each, and their ratio."""
    from hybrid_opt.certify._certificate import dense_u, prove
    from hybrid_opt.certify._condition import check_poses
    from hybrid_opt.planners._optimal import plan_optimal
    from hybrid_opt.problem._loading import load_problem

    problem = load_problem(problems / "paper.yaml")
    path = plan_optimal(problem).path
    u = dense_u(len(path.u))
    repeats = 3 if quick else 10
    t_dense = best_of(lambda: check_poses(problem, *path.curve(u)), repeats)
    proof = prove(problem, path, u)
    t_proof = best_of(lambda: prove(problem, path, u), repeats)
    print(
        f"certification, paper's optimal path ({len(u) - 1} intervals): proof for every u "
        f"{t_proof * 1e3:.1f} ms ({proof.bisections} bisections, proven {proof.proven}); dense "
        f"check {t_dense * 1e3:.1f} ms; ratio {t_proof / t_dense:.1f}x (target <= 200 ms: "
        f"{t_proof / 0.2:.2f} of it)"
    )
    return {"proof_s": t_proof, "dense_s": t_dense, "ratio": t_proof / t_dense}
