"""The force condition's cost: the proof for every u with the force rows against without
them (same path), and a payload problem's whole run against the same motion without a load."""

from __future__ import annotations

from pathlib import Path

from hybrid_opt_bench.kinematics import best_of

__all__ = ["bench_forces"]

#: targets: the proof with forces at most 2x the proof without; the payload run at most 1.3x
PROOF_TARGET, RUN_TARGET = 2.0, 1.3


def _verdict(ratio: float, target: float) -> str:
    return f"{'met' if ratio <= target else 'NOT met'} (target <= {target:g}x)"


def bench_forces(problems: Path, quick: bool = False) -> dict:
    """Ratios measured in one run, best of N each (absolute figures beside them)."""
    import dataclasses

    from hybrid_opt.certify._certificate import dense_u
    from hybrid_opt.certify._path_proof import prove_path
    from hybrid_opt.planners import plan_optimal
    from hybrid_opt.problem import load_problem, load_robot
    from hybrid_opt.runs import run

    loaded = load_problem(problems / "payload.yaml")
    path = plan_optimal(loaded).path
    u = dense_u(len(path.u))
    robot, m = loaded.robot, loaded.margins
    common = {
        "lo_legs": robot.leg_min + m.stroke,
        "hi_legs": robot.leg_max - m.stroke,
        "eps_hex": m.det_hex_ratio,
        "eps_tri": m.det_tri_ratio,
        "max_offset": loaded.detour.max_offset,
    }
    repeats = 2 if quick else 5
    t_plain = best_of(lambda: prove_path(robot, path.enclosure, u, **common), repeats)
    caps = {"force_caps": loaded.force_limits, "load": loaded.load}
    t_force = best_of(lambda: prove_path(robot, path.enclosure, u, **common, **caps), repeats)
    proof_ratio = t_force / t_plain
    print(
        f"forces, payload.yaml's optimal path ({len(u) - 1} intervals): proof for every u "
        f"with forces {t_force * 1e3:.1f} ms, without {t_plain * 1e3:.1f} ms: "
        f"{proof_ratio:.2f}x, {_verdict(proof_ratio, PROOF_TARGET)}"
    )
    # the same motion without a load: the default robot, no payload
    unloaded = dataclasses.replace(loaded, robot=load_robot(problems / "robots" / "default.yaml"))
    unloaded = unloaded.replace(payload=None)
    methods = ["optimal"]
    run(loaded, methods, children=False)  # both NLPs built once before timing
    run(unloaded, methods, children=False)
    t_loaded = best_of(lambda: run(loaded, methods, children=False), repeats)
    t_unloaded = best_of(lambda: run(unloaded, methods, children=False), repeats)
    run_ratio = t_loaded / t_unloaded
    print(
        f"forces, payload.yaml planned, certified and timed (optimal, one process): "
        f"{t_loaded:.3f} s against {t_unloaded:.3f} s without the load: {run_ratio:.2f}x, "
        f"{_verdict(run_ratio, RUN_TARGET)}"
    )
    return {"proof_ratio": proof_ratio, "run_ratio": run_ratio}
