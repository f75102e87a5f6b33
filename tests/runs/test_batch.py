"""hybrid-opt batch: inputs, unique names, results.csv, resume, failures as rows, and the
same statuses in this process, on a LocalCluster of 1 and 2 workers and on a real
``dask scheduler`` + ``dask worker`` pair."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from conftest import PROBLEMS
from hybrid_opt.cli import main
from hybrid_opt.errors import InputError
from hybrid_opt.runs import _batch_jobs as batch_jobs
from hybrid_opt.runs._batch import run_batch
from hybrid_opt.runs._batch_csv import RESULT_COLUMNS, read_results
from hybrid_opt.runs._batch_inputs import collect_inputs
from hybrid_opt.runs._progress import Progress

ROBOT = str((PROBLEMS / "robots" / "default.yaml").resolve())
FAST = {"methods": ["nominal", "greedy"], "timing": False, "plots": False, "progress": False}

# small motions (some certified, some not, one proven infeasible), 21 samples each
GOALS = [
    [30, 20, 40, 0.05, 0.1, 0.1],
    [10, 0, 20, 0, 0, 0],
    [0, 10, 30, 0.05, 0, 0],
    [-20, 10, 10, 0, 0.05, 0],
    [20, -20, 50, 0, 0, 0.1],
    [0, 0, 60, 0.1, 0.1, 0],
    [40, 40, 80, 0.1, 0.1, 0.2],
    [-40, 30, 30, 0, 0, -0.1],
    [5, 5, 5, 0, 0, 0],
    [60, 0, 90, 0, 0.15, 0],
    [0, -50, 20, 0.1, 0, 0],
]


def _write(folder: Path, name: str, goal, start=(0, 0, 0, 0, 0, 0)) -> Path:
    path = folder / f"{name}.yaml"
    data = {"name": name, "robot": ROBOT, "start": list(start), "goal": list(goal), "samples": 21}
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.fixture(scope="module")
def twelve(tmp_path_factory) -> Path:
    """12 problem files: 11 small motions and a start outside the stroke (infeasible)."""
    folder = tmp_path_factory.mktemp("twelve")
    for i, goal in enumerate(GOALS):
        _write(folder, f"p{i:02d}", goal)
    _write(folder, "p11", [30, 20, 40, 0.05, 0.1, 0.1], start=(0, 0, -40, 0, 0, 0))
    return folder


def _statuses(out: Path) -> dict[tuple[str, str], tuple[str, bool]]:
    return {(r["name"], r["method"]): (r["status"], r["certified"]) for r in read_results(out)}


def test_collect_inputs_files_folders_globs(tmp_path, twelve):
    files = collect_inputs([str(twelve), str(twelve / "p0*.yaml"), str(twelve / "p11.yaml")])
    assert len(files) == 12  # each once
    with pytest.raises(InputError, match="no such file"):
        collect_inputs([str(tmp_path / "missing.yaml")])
    with pytest.raises(InputError, match="matches no"):
        collect_inputs([str(tmp_path / "*.yaml")])
    with pytest.raises(InputError, match="holds no"):
        collect_inputs([str(tmp_path)])
    with pytest.raises(InputError, match="no inputs"):
        collect_inputs([])


def test_names_unique_and_safe(tmp_path):
    a = _write(tmp_path, "a", GOALS[1])
    b = tmp_path / "b.yaml"
    b.write_text(a.read_text())  # the same problem name "a"
    c = tmp_path / "c.yaml"
    c.write_text(yaml.safe_dump({**yaml.safe_load(a.read_text()), "name": "../../results.csv"}))
    jobs = batch_jobs.prepare_jobs([a, b, c], tmp_path / "out", ["nominal"])
    names = [j.name for j in jobs]
    assert names == ["a", "a-2", "results.csv-2"]
    assert all(Path(j.out).parent == (tmp_path / "out").resolve() for j in jobs)
    # plain data for the workers: the robot file inlined, no objects
    assert isinstance(jobs[0].data["robot"], dict)


def test_corrupt_file_is_a_row_and_resume_skips_done(tmp_path, twelve):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: [unclosed\n")
    out = tmp_path / "out"
    inputs = [str(twelve / "p00.yaml"), str(twelve / "p11.yaml"), str(bad)]
    seen = []
    s = run_batch(inputs, out, workers=0, on_outcome=seen.append, **FAST)
    assert (s.problems, s.ran, s.input_errors, s.internal_errors) == (3, 3, 1, 0)
    assert s.exit_code == 2  # a file that does not load; the others ran
    rows = read_results(out / "results.csv")
    bad_rows = [r for r in rows if r["source"] == str(bad.resolve())]
    assert len(bad_rows) == 1 and bad_rows[0]["status"] == "input_error"
    assert "bad.yaml" in bad_rows[0]["reason"]
    st = _statuses(out / "results.csv")
    assert st[("p00", "nominal")] == ("certified", True)
    assert st[("p11", "greedy")][0] == "infeasible"
    assert (out / "p00" / "summary.json").is_file()  # the pipeline's own files
    assert not (out / "bad").exists()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["batch"]["complete"] and summary["problems"]["bad"]["verdict"] == "input_error"
    # a second run without --resume is refused; with it, only the broken file runs again
    with pytest.raises(InputError, match="--resume"):
        run_batch(inputs, out, workers=0, **FAST)
    bad.write_text((twelve / "p01.yaml").read_text().replace("p01", "fixed"))
    seen.clear()
    s2 = run_batch(inputs, out, workers=0, resume=True, on_outcome=seen.append, **FAST)
    assert [o.name for o in seen] == ["fixed"]  # only the file that had failed runs again
    # every file ran; p11 has no certified path (exit 3)
    assert (s2.skipped, s2.ran, s2.input_errors, s2.exit_code) == (2, 1, 0, 3)
    rows2 = read_results(out / "results.csv")
    assert len(rows2) == 6 and not any(r["status"] == "input_error" for r in rows2)


def test_crash_is_an_error_row_and_exit_1(tmp_path, twelve, monkeypatch):
    from hybrid_opt.runs import _pipeline as pipeline

    real = pipeline.run

    def flaky(problem, *a, **k):
        if problem.name == "p01":
            raise RuntimeError("boom")
        return real(problem, *a, **k)

    monkeypatch.setattr(pipeline, "run", flaky)
    s = run_batch([str(twelve / "p00.yaml"), str(twelve / "p01.yaml")], tmp_path, workers=0, **FAST)
    assert (s.internal_errors, s.exit_code) == (1, 1)
    row = next(r for r in read_results(tmp_path / "results.csv") if r["name"] == "p01")
    assert row["status"] == "error" and row["reason"] == "internal error: RuntimeError: boom"


def test_results_csv_cut_line_dropped_and_foreign_header_refused(tmp_path):
    path = tmp_path / "results.csv"
    good = ",".join(["n", "/s", "nominal", "certified", "true"] + [""] * 9 + ["1.5"])
    path.write_text(",".join(RESULT_COLUMNS) + "\n" + good + "\nn2,/s2,nomi")
    rows = read_results(path)
    assert len(rows) == 1 and rows[0]["certified"] is True and rows[0]["wall_s"] == 1.5
    path.write_text("a,b\n1,2\n")
    with pytest.raises(InputError, match=r"not the results\.csv"):
        read_results(path)


def test_cli_batch_exit_codes(tmp_path, twelve, capsys):
    out = tmp_path / "o"
    args = ["batch", str(twelve / "p00.yaml"), "--out", str(out), "--workers", "0"]
    rc = main([*args, "--method", "nominal", "--no-timing", "--no-plots"])
    assert rc == 0
    assert "1 certified" in capsys.readouterr().out
    assert main([*args, "--method", "bogus"]) == 2
    assert main(["batch", str(tmp_path / "nope.yaml"), "--out", str(out)]) == 2
    assert main([*args[:-2], "--workers", "-1"]) == 2
    with pytest.raises(SystemExit) as exc:  # argparse: one of --workers, --scheduler
        main([*args, "--scheduler", "tcp://127.0.0.1:1"])
    assert exc.value.code == 2


def test_progress_plain_lines(tmp_path):
    log = (tmp_path / "log").open("w+")
    p = Progress(total=3, skipped=1, stream=log)
    p.update("a", "certified", 1.0)
    p.update("b", "error", 0.5)
    p.close()
    log.seek(0)
    lines = log.read().splitlines()
    assert lines[0].startswith("[2/3] a: certified (1.0 s); certified 1, not certified 0")
    assert "errors 1" in lines[1] and "ETA" in lines[1]


@pytest.mark.slow
def test_same_statuses_in_process_and_on_1_and_2_workers(tmp_path, twelve):
    ref = run_batch([str(twelve)], tmp_path / "inproc", workers=0, **FAST)
    assert (ref.problems, ref.exit_code) == (12, 3)  # p11 is proven infeasible
    want = _statuses(tmp_path / "inproc" / "results.csv")
    assert len(want) == 24
    assert {s for s, _ in want.values()} >= {"certified", "infeasible"}
    for n in (1, 2):
        s = run_batch([str(twelve)], tmp_path / f"w{n}", workers=n, **FAST)
        assert (s.exit_code, s.workers, s.engine) == (3, n, "local-cluster")
        assert _statuses(tmp_path / f"w{n}" / "results.csv") == want
    # the certified paths themselves agree (the greedy planner is deterministic)
    a = (tmp_path / "inproc" / "p03" / "greedy_path.csv").read_text()
    assert a == (tmp_path / "w2" / "p03" / "greedy_path.csv").read_text()


def _dask_bin(name: str) -> str:
    exe = Path(sys.executable).with_name("dask")
    return str(exe) if exe.exists() else shutil.which("dask") or "dask"


@pytest.mark.slow
def test_real_scheduler_and_worker_on_loopback(tmp_path, twelve):
    sched_file = tmp_path / "scheduler.json"
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    log = (tmp_path / "dask.log").open("w")
    sched = subprocess.Popen(
        [_dask_bin("dask"), "scheduler", "--host", "127.0.0.1", "--port", "0",
         "--no-dashboard", "--scheduler-file", str(sched_file)],
        stdout=log, stderr=subprocess.STDOUT, env=env,
    )  # fmt: skip
    worker = None
    try:
        deadline = time.monotonic() + 30
        while not sched_file.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        time.sleep(0.2)
        address = json.loads(sched_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        worker = subprocess.Popen(
            [_dask_bin("dask"), "worker", address, "--nworkers", "1", "--nthreads", "1",
             "--no-dashboard", "--host", "127.0.0.1"],
            stdout=log, stderr=subprocess.STDOUT, env=env, cwd=tmp_path,
        )  # fmt: skip
        inputs = [str(twelve / f"p{i:02d}.yaml") for i in (0, 1, 11)]
        os.environ["DASK_SCHEDULER_ADDRESS"] = address  # the setting, as a user would
        try:
            s = run_batch(inputs, tmp_path / "out", **FAST)
        finally:
            del os.environ["DASK_SCHEDULER_ADDRESS"]
        assert (s.engine, s.exit_code, s.problems) == (address, 3, 3)  # p11: infeasible
        st = _statuses(tmp_path / "out" / "results.csv")
        assert st[("p00", "greedy")] == ("certified", True)
        assert st[("p11", "nominal")][0] == "infeasible"
    finally:
        for proc in (worker, sched):
            if proc is not None:
                proc.terminate()
        for proc in (worker, sched):
            if proc is not None:
                try:
                    proc.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    proc.kill()
        log.close()


@pytest.mark.slow
def test_sigterm_keeps_finished_rows(tmp_path, twelve):
    out = tmp_path / "out"
    six = str(twelve / "p0[0-5].yaml")
    cmd = [sys.executable, "-m", "hybrid_opt.cli", "batch", six, "--out", str(out)]
    cmd += ["--workers", "0", "--method", "nominal,greedy", "--no-timing", "--no-plots"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            csv_path = out / "results.csv"
            if csv_path.exists() and len(csv_path.read_text().splitlines()) >= 3:
                break
            time.sleep(0.05)
        proc.send_signal(15)
        rc = proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert rc == 143, proc.stderr.read().decode()
    rows = read_results(out / "results.csv")
    assert 2 <= len(rows) < 12 and len(rows) % 2 == 0  # whole problems only
    summary = json.loads((out / "summary.json").read_text())
    assert summary["batch"]["complete"] is False
    s = run_batch([six], out, workers=0, resume=True, **FAST)
    assert s.skipped == len(rows) // 2 and s.exit_code == 0
    assert len(read_results(out / "results.csv")) == 12
