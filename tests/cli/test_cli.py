"""The hybrid-opt command: check and solve --method nominal."""

from __future__ import annotations

import json
import os
import re

import numpy as np

from conftest import PROBLEMS
from hybrid_opt.cli import main
from hybrid_opt.outputs._files import PATH_COLUMNS, read_path_csv


def test_check_paper_reports_stroke_break_from_069(capsys):
    assert main(["check", str(PROBLEMS / "paper.yaml")]) == 0
    out = capsys.readouterr().out
    assert "start" in out and "goal" in out
    assert "singularity-free at this delta: yes" in out  # the start
    m = re.search(
        r"leg (\d) above its stroke limit \([\d.]+ > 326\.110 mm\) for u in \[([\d.]+), "
        r"1\.000\]",
        out,
    )
    assert m, out
    assert abs(float(m.group(2)) - 0.69) < 0.01


def test_solve_nominal_writes_files(tmp_path, robot):
    out = tmp_path / "o"
    rc = main(
        [
            "solve",
            str(PROBLEMS / "paper.yaml"),
            "--method",
            "nominal",
            "--out",
            str(out),
            "--no-plots",
        ]
    )
    assert rc == 3  # the paper's nominal path breaks the stroke limits
    summary = json.loads((out / "summary.json").read_text())
    res = summary["results"]["nominal"]
    assert summary["problem"] == "paper-example"
    assert res["certified"] is False and res["status"] == "not_certified"
    assert "leg 5 above its stroke limit" in res["reason"]
    assert res["min_stroke_margin"] < -15
    assert res["path_file"] == "nominal_path_uncertified.csv"
    assert not (out / "nominal_path.csv").exists()
    path = read_path_csv(out / "nominal_path_uncertified.csv")
    assert list(path) == PATH_COLUMNS
    assert len(path["u"]) == 101
    poses = np.column_stack([path[k] for k in ("x", "y", "z", "alpha", "beta", "gamma")])
    legs = robot.leg_lengths(
        poses, np.column_stack([path["delta_z"], path["delta_alpha"], path["delta_beta"]])
    )
    np.testing.assert_allclose(
        legs, np.column_stack([path[f"l{i}"] for i in range(1, 10)]), rtol=1e-12
    )


def test_usage_error_is_exit_2(capsys):
    try:
        main(["solve"])
    except SystemExit as exc:
        assert exc.code == 2
    else:  # pragma: no cover
        raise AssertionError("argparse should exit")


def test_out_that_is_a_file_is_bad_input(tmp_path, capsys):
    f = tmp_path / "taken"
    f.write_text("x")
    assert (
        main(["solve", str(PROBLEMS / "nominal_ok.yaml"), "--method", "nominal", "--out", str(f)])
        == 2
    )
    err = capsys.readouterr().err
    assert "--out" in err and "not a directory" in err and err.count("\n") == 1


def test_timing_override_changes_duration(tmp_path):
    """The problem's timing.v_max / a_max override the robot's: halving both limits makes the
    nominal profile slower by at least sqrt(2)."""
    import yaml

    data = yaml.safe_load((PROBLEMS / "nominal_ok.yaml").read_text())
    data["robot"] = str(PROBLEMS / "robots" / "default.yaml")
    data["timing"] = {"rate_hz": 50, "v_max": 15, "a_max": 50}
    f = tmp_path / "slow.yaml"
    f.write_text(yaml.safe_dump(data))
    durations = {}
    for name, problem in (("fast", PROBLEMS / "nominal_ok.yaml"), ("slow", f)):
        out = tmp_path / name
        assert (
            main(["solve", str(problem), "--method", "nominal", "--out", str(out), "--no-plots"])
            == 0
        )
        durations[name] = json.loads((out / "summary.json").read_text())["results"]["nominal"]
        prof = read_path_csv(out / "nominal_profile.csv")
        if name == "slow":
            v = np.column_stack([prof[f"v{i}"] for i in range(1, 10)])
            assert np.max(np.abs(v)) <= 15 * (1 + 1e-9)
            assert np.allclose(np.diff(prof["t"])[:-1], 0.02)
    assert durations["slow"]["duration_s"] >= np.sqrt(2) * durations["fast"]["duration_s"]


def test_method_all_exit_code_follows_optimal(tmp_path, capsys):
    """On greedy_fails the greedy planner fails but the optimal one certifies: exit 0, and the
    greedy failure is printed with its reason."""
    out = tmp_path / "gf"
    rc = main(
        [
            "solve",
            str(PROBLEMS / "greedy_fails.yaml"),
            "--out",
            str(out),
            "--no-plots",
            "--no-timing",
        ]
    )
    assert rc == 0
    text = capsys.readouterr().out
    assert "greedy: failed: at u = 0.560" in text
    summary = json.loads((out / "summary.json").read_text())["results"]
    assert set(summary) == {"nominal", "greedy", "optimal", "optimal_fast"}
    assert summary["optimal"]["certified"] and not summary["greedy"]["certified"]


def test_failure_while_writing_leaves_nothing(tmp_path, monkeypatch):
    """Outputs are staged and moved in only when complete: a failure part-way (here in the
    figures) leaves neither the output folder nor the staging folder behind."""
    import hybrid_opt.outputs

    def broken(*args, **kwargs):
        raise RuntimeError("figure failed")

    monkeypatch.setattr(hybrid_opt.outputs, "plot_results", broken)
    out = tmp_path / "o"
    assert (
        main(["solve", str(PROBLEMS / "nominal_ok.yaml"), "--method", "nominal", "--out", str(out)])
        == 1
    )
    assert list(tmp_path.iterdir()) == []


def test_the_command_ends_at_once_after_its_exit_handlers_and_flushes(tmp_path):
    """``hybrid-opt`` (cli.console) skips the interpreter's teardown with os._exit, after
    the exit handlers, whose output, like the command's, reaches a piped stdout."""
    import subprocess
    import sys

    code = (
        "import atexit, sys\n"
        "from hybrid_opt import cli\n"
        "atexit.register(lambda: print('handler ran'))\n"
        f"sys.argv = ['hybrid-opt', 'check', {str(PROBLEMS / 'paper.yaml')!r}]\n"
        "cli.console()\n"
        "print('not reached')\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}  # block-buffered
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120
    )
    assert done.returncode == 0, done.stderr
    assert "paper-example" in done.stdout and done.stdout.rstrip().endswith("handler ran")
    assert "not reached" not in done.stdout


def test_check_says_when_a_load_is_given_without_force_limits(tmp_path, capsys):
    """A payload on a robot without actuators.f_max: nothing about forces is checked, and
    check says so (a user would otherwise read the silence as 'the forces are fine')."""
    text = (
        (PROBLEMS / "payload.yaml")
        .read_text()
        .replace("robot: robots/loaded.yaml", f"robot: {PROBLEMS / 'robots' / 'default.yaml'}")
    )
    (tmp_path / "p.yaml").write_text(text)
    assert main(["check", str(tmp_path / "p.yaml")]) == 0
    out = capsys.readouterr().out
    assert "the actuator forces are not checked" in out
    assert main(["check", str(PROBLEMS / "payload.yaml")]) == 0
    assert "not checked" not in capsys.readouterr().out
