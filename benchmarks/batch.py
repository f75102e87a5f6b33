"""Batch throughput on 2 workers against 1 (target >= 1.8x), and workspace poses per second
per core."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

__all__ = ["bench_batch", "bench_workspace", "make_problems"]


def make_problems(folder: Path, robot: Path, n: int, seed: int = 0) -> list[Path]:
    """``n`` small random motions from home (within +-40 mm, +-0.1 rad), 101 samples."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        goal = np.concatenate([rng.uniform(-40, 40, 2), rng.uniform(0, 60, 1)])
        goal = np.concatenate([goal, rng.uniform(-0.1, 0.1, 3)]).round(4).tolist()
        data = {"name": f"bench{i:03d}", "robot": str(robot.resolve()), "start": [0] * 6}
        data["goal"] = goal
        path = folder / f"bench{i:03d}.yaml"
        path.write_text(yaml.safe_dump(data))
        out.append(path)
    return out


def _steady(jobs, workers: int) -> tuple[float, list, float]:
    """Seconds for the jobs on a LocalCluster that is already up and has imported the
    library, their outcomes, and the seconds the cluster took to start and warm up."""
    from distributed import Client

    from hybrid_opt.runs._batch_engine import _dask_stream, _quiet_dask, local_cluster

    with _quiet_dask():
        t0 = time.perf_counter()
        cluster = local_cluster(workers)
        client = Client(cluster)
        try:
            client.run(_warm)
            start = time.perf_counter() - t0
            t1 = time.perf_counter()
            outcomes = list(_dask_stream(client, jobs))
            return time.perf_counter() - t1, outcomes, start
        finally:
            client.close()
            cluster.close()


def _warm() -> None:
    import hybrid_opt.runs._pipeline
    import hybrid_opt.timing._time_optimal  # noqa: F401  (the timing stage)


def bench_batch(problems: Path, quick: bool = False) -> dict:
    """Throughput of ``hybrid-opt batch`` (greedy + optimal, timed, no figures) on 1 and 2
    workers, the cluster started and warmed first."""
    from hybrid_opt.runs._batch_inputs import collect_inputs
    from hybrid_opt.runs._batch_jobs import prepare_jobs

    n = 8 if quick else 40
    out: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        make_problems(folder, problems / "robots" / "default.yaml", n)
        files = collect_inputs([str(folder)])
        times, cpus = {}, {}
        for workers in (1, 2):
            jobs = prepare_jobs(files, folder / f"out{workers}", ["greedy", "optimal"], plots=False)
            secs, outcomes, start = _steady(jobs, workers)
            cpu = sum(o.cpu_s for o in outcomes)
            times[workers], cpus[workers] = secs, cpu
            certified = sum(o.verdict == "certified" for o in outcomes)
            print(
                f"batch, {n} problems (greedy + optimal, timed, no figures) on {workers} "
                f"worker(s): {secs:.2f} s = {n / secs:.2f} problems/s ({certified} certified); "
                f"worker CPU {cpu:.1f} s = {cpu / (secs * workers):.0%} of {workers} core(s) "
                f"(the rest went to other processes); cluster start {start:.1f} s"
            )
        ratio = times[1] / times[2]
        share = {w: cpus[w] / (times[w] * w) for w in (1, 2)}
        normalised = ratio * share[1] / share[2]
        print(
            f"batch throughput 2 workers / 1 worker: {ratio:.2f}x (target >= 1.8x); "
            f"{normalised:.2f}x with the CPU share each run got equalised"
        )
        out.update(seconds=times, cpu_s=cpus, ratio=ratio, normalised_ratio=normalised)
    return out


def bench_workspace(problems: Path, quick: bool = False) -> dict:
    """Workspace poses per second per core: one core (in this process), then all cores, and
    the target case of 10^6 poses x 21 Deltas (not in quick mode)."""
    from hybrid_opt.runs._workspace import run_workspace

    robot = problems / "robots" / "default.yaml"
    res = {}
    with tempfile.TemporaryDirectory() as tmp:
        small = ["x=-150:150:41", "y=-150:150:41", "z=0:150:21" if quick else "z=0:150:61"]
        for workers in (0, None):
            r = run_workspace(robot, small, Path(tmp) / f"w{workers}", workers=workers, plots=False)
            label = "1 core (this process)" if workers == 0 else f"{r.workers} worker processes"
            print(
                f"workspace, {r.poses:,} poses x {r.deltas} Deltas on {label}: "
                f"{r.compute_s:.2f} s = {r.poses / r.compute_s:,.0f} poses/s wall; "
                f"{r.poses_per_s_per_core:,.0f} poses/s per core "
                f"({r.poses_per_s_per_core * r.deltas:,.0f} evaluations/s per core)"
            )
            res[workers or "all"] = r.poses_per_s_per_core
        if not quick:
            big = ["x=-150:150:101", "y=-150:150:101", "z=0:150:98"]
            r = run_workspace(robot, big, Path(tmp) / "big")
            print(
                f"workspace, {r.poses:,} poses x {r.deltas} Deltas (the target case): "
                f"{r.compute_s:.1f} s computing, {r.wall_s:.1f} s with files and figures on "
                f"{r.workers} workers (target < 60 s)"
            )
            res["big_wall_s"] = r.wall_s
    return res
