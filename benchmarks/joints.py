"""The joint-angle and clearance conditions' cost: the proof for every u with their rows
against the same proof without them, on the same path."""

from __future__ import annotations

from pathlib import Path

from hybrid_opt_bench.kinematics import best_of

__all__ = ["bench_joints"]

#: target: the proof with the joint and clearance rows at most 1.5x the proof without
PROOF_TARGET = 1.5


def bench_joints(problems: Path, quick: bool = False) -> dict:
    """The ratio measured in one run, best of N each, the two proofs interleaved (absolute
    figures beside it)."""
    import time

    from hybrid_opt.certify._certificate import dense_u
    from hybrid_opt.certify._path_proof import prove_path
    from hybrid_opt.planners import plan_optimal
    from hybrid_opt.problem import load_problem

    name = "joint_limits.yaml"
    problem = load_problem(problems / name)
    result = plan_optimal(problem)
    path = result.path
    u = dense_u(len(path.u))
    robot, m = problem.robot, problem.margins
    common = {
        "lo_legs": robot.leg_min + m.stroke,
        "hi_legs": robot.leg_max - m.stroke,
        "eps_hex": m.det_hex_ratio,
        "eps_tri": m.det_tri_ratio,
        "max_offset": problem.detour.max_offset,
    }
    rows = {"joint_limits": problem.joint_limits, "clearance": problem.clearance_limit}
    repeats = 3 if quick else 7
    best = {"plain": float("inf"), "rows": float("inf")}
    for _ in range(repeats):  # interleaved: a drift of the machine's speed hits both alike
        best["plain"] = min(
            best["plain"], best_of(lambda: prove_path(robot, path.enclosure, u, **common), 1)
        )
        t0 = time.perf_counter()
        proof = prove_path(robot, path.enclosure, u, **common, **rows)
        best["rows"] = min(best["rows"], time.perf_counter() - t0)
    ratio = best["rows"] / best["plain"]
    verdict = f"{'met' if ratio <= PROOF_TARGET else 'NOT met'} (target <= {PROOF_TARGET:g}x)"
    print(
        f"joints, {name}'s optimal path ({len(u) - 1} intervals, proven: {proof.proven}): proof "
        f"for every u with the joint and clearance rows {best['rows'] * 1e3:.1f} ms, without "
        f"{best['plain'] * 1e3:.1f} ms: {ratio:.2f}x, {verdict}"
    )
    return {"proof_ratio": ratio}
