"""hybrid-opt workspace: the grid, the limits, and every reported figure against the
per-pose check (:func:`hybrid_opt.check_poses`) at the same poses and Deltas."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

import hybrid_opt as ho
from conftest import PROBLEMS
from hybrid_opt.cli import main
from hybrid_opt.errors import InputError
from hybrid_opt.runs._workspace import MAX_EVALUATIONS, run_workspace
from hybrid_opt.runs._workspace_grid import Margins, parse_grid

ROBOT = PROBLEMS / "robots" / "default.yaml"
GRID = ["x=-150:150:7", "y=-120:120:5", "z=-20:140:5"]


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _agree(problem, rows, deltas, rng, n=40):
    """Rows (a sample) agree with check_poses at every grid Delta."""
    for i in rng.choice(len(rows), size=min(n, len(rows)), replace=False):
        r = rows[i]
        pose = np.array([float(r[c]) for c in ("x", "y", "z", "alpha", "beta", "gamma")])
        chk = ho.check_poses(problem, np.repeat(pose[None], len(deltas), axis=0), deltas)
        assert bool(int(r["feasible"])) == bool(chk.ok.any()), r
        runs = []
        for k, ok in enumerate(chk.ok):
            if ok and (k == 0 or not chk.ok[k - 1]):
                runs.append([deltas[k], deltas[k]])
            if ok:
                runs[-1][1] = deltas[k]
        _proven_within(problem, pose, r["delta_intervals"], runs)
        k = int(np.argmin(np.abs(deltas - float(r["delta_best"]))))
        best = chk.take([k]).worst()["normalised_margin"]
        assert float(r["margin_best"]) == pytest.approx(best, rel=1e-5, abs=1e-6)
        if chk.ok.any():  # the best admissible Delta of the grid
            assert chk.ok[k]
            others = [chk.take([j]).worst()["normalised_margin"] for j in np.flatnonzero(chk.ok)]
            assert best == pytest.approx(max(others), abs=1e-9)


def _proven_within(problem, pose, text, runs):
    """The proven intervals ``lo:hi;...`` of a row lie each inside a run of admissible grid
    values (a pose admissible on the grid) and are admissible at their ends and middle."""
    for part in filter(None, text.split(";")):
        a, b = map(float, part.split(":"))
        if runs:
            # (the grid's values are linspace's to 1e-15: the map evaluates 0.35, not
            # 0.35000000000000003)
            assert any(lo - 1e-12 <= a <= b <= hi + 1e-12 for lo, hi in runs), (pose, part)
        probe = np.array([a, 0.5 * (a + b), b])
        assert ho.check_poses(problem, np.repeat(pose[None], 3, axis=0), probe).ok.all()


def test_points_agree_with_check_poses_problem_margins(tmp_path):
    problem = ho.load_problem(PROBLEMS / "paper.yaml")  # its margins and delta_bounds
    res = run_workspace(
        PROBLEMS / "paper.yaml", GRID, tmp_path, orientation="0.05,0,0.1", workers=0
    )
    rows = _rows(tmp_path / "workspace.csv")
    assert len(rows) == res.poses == 7 * 5 * 5
    assert 0 < res.feasible < res.poses  # the grid crosses the boundary
    lo, hi = problem.delta_bounds
    _agree(problem, rows, np.linspace(lo, hi, 21), np.random.default_rng(0))
    meta = json.loads((tmp_path / "workspace.json").read_text())
    assert meta["margins"]["det_hex_ratio"] == problem.margins.det_hex_ratio
    assert meta["feasible"] == sum(int(r["feasible"]) for r in rows)
    assert (tmp_path / "workspace_slices.png").stat().st_size > 1000
    assert (tmp_path / "workspace_volume.png").stat().st_size > 1000


@pytest.mark.slow
def test_robot_defaults_and_two_workers_match_one(tmp_path):
    # a robot file: a problem's default margins (ratios 0.1, stroke 0, Delta in [0, 1])
    problem = ho.load_problem(PROBLEMS / "nominal_ok.yaml").replace(
        margins={"det_hex_ratio": 0.1, "det_tri_ratio": 0.1, "stroke": 0}
    )
    a = run_workspace(ROBOT, GRID, tmp_path / "a", workers=0, plots=False, n_deltas=11)
    b = run_workspace(ROBOT, GRID, tmp_path / "b", workers=2, plots=False, n_deltas=11, chunk=40)
    assert b.workers == 2
    assert (tmp_path / "a" / "workspace.csv").read_text() == (
        tmp_path / "b" / "workspace.csv"
    ).read_text()
    rows = _rows(tmp_path / "a" / "workspace.csv")
    _agree(problem, rows, np.linspace(0, 1, 11), np.random.default_rng(1))
    assert a.feasible == sum(int(r["feasible"]) for r in rows)


def test_per_freedom_contains_scalar(tmp_path):
    s = run_workspace(ROBOT, GRID, tmp_path / "s", workers=0, plots=False, n_deltas=6)
    p = run_workspace(
        ROBOT, GRID, tmp_path / "p", workers=0, plots=False, delta_mode="per-freedom", n_deltas=6
    )
    assert p.deltas == 216
    rs, rp = _rows(tmp_path / "s" / "workspace.csv"), _rows(tmp_path / "p" / "workspace.csv")
    for a, b in zip(rs, rp, strict=True):
        assert int(b["feasible"]) >= int(a["feasible"])  # the diagonal is among the boxes
        if int(a["feasible"]):  # the same scalar runs, proven alike
            assert a["delta_intervals"] == b["delta_intervals"]
        else:  # a scalar window is a box of the 3-D search
            assert b["delta_intervals"] == ""
            assert a["verdict"] != "feasible" or b["verdict"] != "infeasible"
        assert float(b["margin_best"]) >= float(a["margin_best"]) - 1e-6
    assert p.feasible >= s.feasible


def test_grid_parsing_and_the_cap(tmp_path, capsys):
    g = parse_grid(["x=-1:1:3", "gamma=0.2"], orientation="0.1,0,0.5")
    assert g.shape == (3, 1, 1, 1, 1, 1)
    want = [[v, 0, 0, 0.1, 0, 0.2] for v in (-1, 0, 1)]
    assert g.poses(0, 3).tolist() == want
    for bad in (["w=1:2:3"], ["x=1:2"], ["x=2:1:3"], ["x=0:1:2.5"], ["x=1", "x=2"], ["z=0:1e9:2"]):
        with pytest.raises(InputError, match="--grid"):
            parse_grid(bad)
    with pytest.raises(InputError, match="--orientation"):
        parse_grid(["x=0"], orientation="1,2")
    # refused before any work, with the estimate
    big = ["x=-150:150:401", "y=-150:150:401", "z=0:150:401"]
    with pytest.raises(InputError, match=r"over the limit .* about \d+ s"):
        run_workspace(ROBOT, big, tmp_path / "big", workers=0)
    assert not (tmp_path / "big").exists()
    n = MAX_EVALUATIONS // 21 // 1000 + 1
    cmd = ["workspace", str(ROBOT), "--grid", "x=0:1:1000", f"y=0:1:{n}", "--out", str(tmp_path)]
    assert main(cmd) == 2
    assert "evaluations" in capsys.readouterr().err


def test_cli_workspace(tmp_path, capsys):
    rc = main(
        [
            *("workspace", str(ROBOT), "--grid", "x=-50:50:3", "z=0:50:3"),
            *("--out", str(tmp_path), "--workers", "0", "--no-plots"),
        ]
    )
    assert rc == 0
    assert "9 poses x 21 Deltas" in capsys.readouterr().out
    header = (tmp_path / "workspace.csv").read_text().splitlines()[0]
    assert header == (
        "x,y,z,alpha,beta,gamma,feasible,verdict,delta_best,margin_best,delta_witness,"
        "delta_intervals"
    )


def test_sampled_intervals_lie_in_the_proven_set(tmp_path):
    """Every admissible grid Delta of a row is inside a box the proof declares admissible
    (or undecided): sampled intervals never claim what the proof refutes."""
    from hybrid_opt.certify._delta_set import delta_admissible_set

    robot = ho.load_robot(ROBOT)
    run_workspace(ROBOT, ["x=-150:150:5", "z=0:140:3"], tmp_path, workers=0, plots=False)
    for r in _rows(tmp_path / "workspace.csv")[::3]:
        pose = [float(r[c]) for c in ("x", "y", "z", "alpha", "beta", "gamma")]
        ds = delta_admissible_set(
            robot, pose, lo_legs=robot.leg_min, hi_legs=robot.leg_max, eps_hex=0.1, eps_tri=0.1
        )
        boxes = np.concatenate([ds.admissible, ds.undecided])[:, 0, :]
        for run in filter(None, r["delta_intervals"].split(";")):
            for d in map(float, run.split(":")):
                assert any(lo - 1e-6 <= d <= hi + 1e-6 for lo, hi in boxes), (pose, d)
        if not int(r["feasible"]):
            continue
        assert len(ds.admissible), pose


@pytest.mark.slow
def test_a_map_under_a_load_keeps_the_forces_within_their_caps(tmp_path):
    """payload.yaml's map: every row agrees with check_poses (forces included), the map says
    which caps it used, and the force condition is what removes the poses that the same
    problem on a robot without force limits keeps."""
    problem = ho.load_problem(PROBLEMS / "payload.yaml")
    grid, orientation = ["x=-60:60:7", "y=-60:60:5", "z=0:60:5"], "-0.215,-0.018,-0.127"
    loaded = run_workspace(
        PROBLEMS / "payload.yaml", grid, tmp_path / "a", orientation=orientation, workers=0
    )
    rows = _rows(tmp_path / "a" / "workspace.csv")
    lo, hi = problem.delta_bounds
    _agree(problem, rows, np.linspace(lo, hi, 21), np.random.default_rng(1), n=25)
    meta = json.loads((tmp_path / "a" / "workspace.json").read_text())
    assert meta["margins"]["force_caps_n"] == pytest.approx(list(problem.force_limits))
    text = (PROBLEMS / "payload.yaml").read_text()
    unlimited_file = tmp_path / "unlimited.yaml"
    unlimited_file.write_text(text.replace("robot: robots/loaded.yaml", f"robot: {ROBOT}"))
    unlimited = run_workspace(
        unlimited_file, grid, tmp_path / "b", orientation=orientation, workers=0, plots=False
    )
    assert (
        "force_caps_n" not in json.loads((tmp_path / "b" / "workspace.json").read_text())["margins"]
    )
    assert 0 < loaded.feasible < unlimited.feasible <= loaded.poses


@pytest.mark.parametrize(
    "spec",
    [
        ["x=-150:150:101", "y=-150:150:7", "z=0:150:9"],
        ["alpha=-0.3:0.3:7", "z=1:2:3", "gamma=0.1:0.2:4"],  # angles inside the (z..) part
        ["x=1.23456789"],
    ],
)
def test_pose_text_is_each_poses_own_formatting(spec):
    """The CSV's pose columns, formatted once per distinct part, read as each pose's six
    values in ``.6g``, over the whole grid and over a range cutting both parts."""
    g = parse_grid(spec, "0.01,0.02,0.03")
    for lo, hi in ((0, g.size), (g.size // 3, g.size // 2 + 1)):
        want = [",".join(f"{v:.6g}" for v in row) for row in g.poses(lo, hi).tolist()]
        assert g.pose_text(lo, hi) == want


def test_witness_text_is_each_values_own_formatting():
    """The witness column, each distinct value formatted once: ``.6g`` where it reads back,
    else the shortest exact text, empty for nan; -0.0 and 0.0 keep their own texts."""
    from hybrid_opt.runs._workspace_eval import _fmt_column

    rng = np.random.default_rng(2)
    values = np.concatenate(
        [rng.choice(np.linspace(0, 1, 21), 50), rng.random(20), [np.nan, -0.0, 0.0, np.nan]]
    )
    rng.shuffle(values)
    want = [
        "" if v != v else (f"{v:.6g}" if float(f"{v:.6g}") == v else repr(v))
        for v in values.tolist()
    ]
    assert _fmt_column(values) == want and "-0" in want and "0" in want


def _pooled_map(out):
    """A three-pose map cut into chunks of one pose for two workers: the pool's path."""
    return run_workspace(
        PROBLEMS / "robots" / "default.yaml", ["x=-5:5:3"], out, workers=2, chunk=1, plots=False
    )


def test_only_pool_workers_change_their_malloc(tmp_path, monkeypatch):
    """The map's pool workers keep freed memory (glibc's mallopt); a map run in the caller's
    own process (``workers=0``) leaves the caller's allocator as it is."""
    from hybrid_opt.runs import _workspace_eval

    calls = []
    monkeypatch.setattr(_workspace_eval, "_keep_freed_memory", lambda: calls.append(1))
    run_workspace(
        PROBLEMS / "robots" / "default.yaml", ["x=-5:5:3"], tmp_path / "w", workers=0, plots=False
    )
    assert not calls
    robot = ho.load_robot(PROBLEMS / "robots" / "default.yaml")
    deltas = np.repeat(np.linspace(0, 1, 3)[:, None], 3, axis=1)
    _workspace_eval._init_worker(robot, Margins(), parse_grid(["x=0"]), deltas, np.arange(3))
    assert not calls  # the default: the caller's process
    # the pool's workers are set up with pool=True (the pool itself is not started here)
    from hybrid_opt.runs import _workspace

    seen = {}

    class Started(Exception):
        pass

    def pool(**kwargs):
        seen.update(kwargs)
        raise Started

    monkeypatch.setattr(_workspace, "ProcessPoolExecutor", pool)
    with pytest.raises(Started):
        _pooled_map(tmp_path / "p")
    _parent, init, *args = seen["initargs"]
    init(*args)
    assert calls == [1]
    _workspace_eval._keep_freed_memory()  # the real one: glibc's mallopt, or nothing


def test_workers_that_end_early_are_told_and_nothing_is_written(tmp_path, monkeypatch):
    """A pool whose workers end before the map is computed (killed, or unable to start)
    raises WorkersError naming both causes and the fix; no output folder is written."""
    from concurrent.futures.process import BrokenProcessPool

    from hybrid_opt.errors import WorkersError
    from hybrid_opt.runs import _workspace

    class Broken:
        def __init__(self, **kwargs):
            pass

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return False

        def map(self, *args):
            raise BrokenProcessPool("a process in the pool was terminated abruptly")

    monkeypatch.setattr(_workspace, "ProcessPoolExecutor", Broken)
    with pytest.raises(WorkersError, match='if __name__ == "__main__"') as err:
        _pooled_map(tmp_path / "w")
    assert "out of memory" in str(err.value) and "workers=0" in str(err.value)
    assert not (tmp_path / "w").exists()


def test_a_script_without_a_main_guard_gets_the_reason(tmp_path):
    """The real case: a script calling run_workspace at its top level; its spawned workers
    import it, cannot start a pool of their own, and end."""
    import subprocess
    import sys

    script = tmp_path / "map.py"
    robot = PROBLEMS / "robots" / "default.yaml"
    script.write_text(
        "from hybrid_opt.runs import run_workspace\n"
        f"run_workspace({str(robot)!r}, ['x=-150:150:41', 'y=-150:150:41', 'z=0:150:3'],\n"
        "              'out', workers=2, plots=False)\n"
    )
    proc = subprocess.run(
        [sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True, timeout=300
    )
    assert proc.returncode != 0
    assert "WorkersError" in proc.stderr and '__name__ == "__main__"' in proc.stderr
    assert not (tmp_path / "out").exists()


@pytest.fixture
def single_threaded(monkeypatch):
    """Forks allowed although an earlier test left a thread behind (Dask's offload pool)."""
    import hybrid_opt._runtime.forked as forked

    monkeypatch.setattr(forked, "_single_threaded", lambda: True)
    return forked


def test_the_slices_drawn_by_a_child_are_those_drawn_alone(tmp_path, monkeypatch, single_threaded):
    """With two processors a forked child draws the slices while the map's process writes
    workspace.csv and draws the volume figure: the same files as one process writes."""
    import os

    forks = []
    real_fork = os.fork

    def counting_fork():
        forks.append(1)
        return real_fork()

    grid = ["x=-150:150:9", "y=-150:150:9", "z=0:150:4"]
    monkeypatch.setattr(single_threaded, "processors", lambda: 2)
    monkeypatch.setattr(os, "fork", counting_fork)
    run_workspace(ROBOT, grid, tmp_path / "two", workers=0)
    assert forks == [1]
    monkeypatch.setattr(single_threaded, "processors", lambda: 1)
    run_workspace(ROBOT, grid, tmp_path / "one", workers=0)
    assert forks == [1]
    names = ["workspace.csv", "workspace_slices.png", "workspace_volume.png"]
    for name in names:
        assert (tmp_path / "two" / name).read_bytes() == (tmp_path / "one" / name).read_bytes()
    assert sorted(p.name for p in (tmp_path / "two").iterdir()) == sorted(
        [*names, "workspace.json"]
    )


def test_a_failing_slices_child_leaves_them_to_the_map(tmp_path, monkeypatch, single_threaded):
    """A child that cannot draw costs nothing but the time: the slices are drawn here."""
    import os

    from hybrid_opt.outputs import _workspace_figures as figures

    parent = os.getpid()
    real = figures._plot_slices
    calls = []

    def fails_in_a_child(*args, **kwargs):
        calls.append(os.getpid() == parent)
        if os.getpid() != parent:
            raise RuntimeError("a child that cannot draw")
        return real(*args, **kwargs)

    monkeypatch.setattr(single_threaded, "processors", lambda: 2)
    monkeypatch.setattr(figures, "_plot_slices", fails_in_a_child)
    run_workspace(ROBOT, ["x=-150:150:5", "z=0:150:3"], tmp_path, workers=0)
    assert calls == [True]  # the child's call is not seen here: only the parent's
    assert (tmp_path / "workspace_slices.png").stat().st_size > 1000
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]
