"""The exit-code table of every command (README.md, hybrid_opt.cli), each code produced by
a real small case; the one ``--method`` grammar of solve and batch; help text with defaults;
``bench`` without a name; results.csv's ``timing`` column."""

from __future__ import annotations

import argparse
import ast
import json
import re
from pathlib import Path

import pytest
import yaml

from conftest import PROBLEMS, ROOT
from hybrid_opt.cli import BENCH_CHOICES, build_parser, main, parse_methods
from hybrid_opt.errors import InputError
from hybrid_opt.runs._batch_csv import RESULT_COLUMNS, TIMED, TIMING_OFF, read_results

ROBOT = str((PROBLEMS / "robots" / "default.yaml").resolve())
NOMINAL_OK = str(PROBLEMS / "nominal_ok.yaml")
#: v_max typed in m/s where mm/s belongs: the profile would need ~95,000 rows at 100 Hz,
#: over the row limit, so the certified path is not timed (and cheaply so)
SLOW = {"v_max": 0.03}


def _problem(folder: Path, name: str, **extra) -> Path:
    data = yaml.safe_load((PROBLEMS / "nominal_ok.yaml").read_text())
    data.update(name=name, robot=ROBOT, **extra)
    path = folder / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _task(folder: Path, name: str, **extra) -> Path:
    data = yaml.safe_load((PROBLEMS / "task_square.yaml").read_text())
    data.update(name=name, robot=ROBOT, samples=41, **extra)
    path = folder / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _results(out: Path) -> dict[str, dict]:
    return {r["name"]: r for r in read_results(out / "results.csv")}


# --- solve ------------------------------------------------------------------------------


def test_solve_certified_but_not_timed_exits_4(tmp_path, capsys):
    f = _problem(tmp_path, "slow", timing=SLOW)
    out = tmp_path / "o"
    assert main(["solve", str(f), "--method", "nominal", "--out", str(out), "--no-plots"]) == 4
    text = capsys.readouterr().out
    assert "nominal: not timed: the nominal profile would have at least" in text
    res = json.loads((out / "summary.json").read_text())["results"]["nominal"]
    assert res["certified"] is True and res["duration_s"] is None
    assert res["timing"].startswith("not timed: ") and "over the limit of 50,000" in res["timing"]
    assert not (out / "nominal_profile.csv").exists()
    # timing not asked for: the certified path is all that was wanted
    args = ["solve", str(f), "--method", "nominal", "--out", str(tmp_path / "n"), "--no-plots"]
    assert main([*args, "--no-timing"]) == 0


def test_task_solve_certified_but_not_timed_exits_4_naming_the_segment(tmp_path, capsys):
    f = _task(tmp_path, "slow-task", timing=SLOW)
    args = ["solve", str(f), "--method", "nominal", "--out", str(tmp_path / "o"), "--no-plots"]
    assert main(args) == 4
    text = capsys.readouterr().out
    assert "nominal: segment 0 (waypoints 0 -> 3): not timed: the nominal profile" in text


def test_solve_method_grammar_optimal_fast_and_lists(tmp_path, capsys):
    out = tmp_path / "fast"
    args = ["--out", str(out), "--no-plots", "--no-timing"]
    assert main(["solve", NOMINAL_OK, "--method", "optimal_fast", *args]) == 0
    res = json.loads((out / "summary.json").read_text())["results"]
    assert list(res) == ["optimal_fast"] and res["optimal_fast"]["certified"]
    # a list, in its order; optimal decides the exit code though greedy is named first and
    # fails on greedy_fails
    out = tmp_path / "list"
    gf = str(PROBLEMS / "greedy_fails.yaml")
    args = ["--out", str(out), "--no-plots", "--no-timing"]
    assert main(["solve", gf, "--method", "greedy, optimal", *args]) == 0
    res = json.loads((out / "summary.json").read_text())["results"]
    assert list(res) == ["greedy", "optimal"]
    assert res["optimal"]["certified"] and res["greedy"]["status"] == "failed"
    # without optimal, greedy decides
    out = tmp_path / "ng"
    args = ["--out", str(out), "--no-plots", "--no-timing"]
    assert main(["solve", gf, "--method", "greedy,nominal", *args]) == 3
    capsys.readouterr()


@pytest.mark.parametrize(
    "method, named",
    [("optimal,fastest", "'fastest'"), ("greedy,", "empty name"), ("Optimal", "'Optimal'")],
)
def test_a_bad_method_is_one_line_exit_2_and_nothing_written(tmp_path, capsys, method, named):
    out = tmp_path / "o"
    for command in (["solve", NOMINAL_OK], ["batch", NOMINAL_OK, "--workers", "0"]):
        assert main([*command, "--method", method, "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and named in err and err.startswith("hybrid-opt: error: ")
        assert "known: nominal, greedy, optimal, optimal_fast, all" in err
        assert not out.exists()


def test_parse_methods():
    assert parse_methods("all") == ("all",)
    assert parse_methods(" greedy , optimal_fast,greedy") == ("greedy", "optimal_fast")
    with pytest.raises(InputError, match="unknown method 'x'"):
        parse_methods("nominal,x")


# --- check ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "name, code",
    [
        ("paper.yaml", 0),  # its nominal path breaks, but a path may exist: valid, feasible
        ("yaw_infeasible.yaml", 3),
        ("joint_infeasible.yaml", 3),
        ("task_square.yaml", 0),
    ],
)
def test_check_exit_code(name, code, capsys):
    assert main(["check", str(PROBLEMS / name)]) == code
    text = capsys.readouterr().out
    assert ("proven infeasible: " in text) == (code == 3)


def test_check_of_a_task_with_a_waypoint_out_of_stroke_exits_3(tmp_path, capsys):
    data = {
        "name": "low-waypoint",
        "robot": ROBOT,
        "waypoints": [[0, 0, 20, 0, 0, 0], [0, 0, -40, 0, 0, 0], [0, 0, 20, 0, 0, 0]],
    }
    f = tmp_path / "t.yaml"
    f.write_text(yaml.safe_dump(data))
    assert main(["check", str(f)]) == 3
    text = capsys.readouterr().out
    assert "proven infeasible: waypoint 1 breaks the singularity-free condition" in text


# --- batch ------------------------------------------------------------------------------


def test_batch_exit_codes_and_the_timing_column(tmp_path, capsys):
    slow = _problem(tmp_path, "slow", timing=SLOW)
    slow_task = _task(tmp_path, "slow-task", timing=SLOW)
    out_of_stroke = str(PROBLEMS / "start_out_of_stroke.yaml")
    base = ["--workers", "0", "--method", "nominal", "--no-plots"]

    def batch(name, *inputs, flags=()):
        return main(["batch", *map(str, inputs), "--out", str(tmp_path / name), *base, *flags])

    assert batch("ok", NOMINAL_OK) == 0  # every problem certified and timed
    assert _results(tmp_path / "ok")["nominal-ok"]["timing"] == TIMED
    assert batch("untimed", NOMINAL_OK, slow, slow_task) == 4
    rows = _results(tmp_path / "untimed")
    assert rows["slow"]["certified"] and rows["slow"]["duration_s"] is None
    assert rows["slow"]["timing"].startswith("not timed: the nominal profile would have")
    assert rows["slow-task"]["timing"].startswith("segment 0: not timed: the nominal profile")
    assert rows["nominal-ok"]["timing"] == TIMED
    assert "3 certified (2 of them not timed)" in capsys.readouterr().out
    summary = json.loads((tmp_path / "untimed" / "summary.json").read_text())["batch"]
    assert (summary["certified"], summary["not_timed"]) == (3, 2)
    assert batch("notiming", slow, flags=["--no-timing"]) == 0  # timing not asked for
    assert _results(tmp_path / "notiming")["slow"]["timing"] == TIMING_OFF
    # a problem without a certified path outranks one not timed
    assert batch("infeasible", slow, out_of_stroke) == 3
    row = _results(tmp_path / "infeasible")["start-out-of-stroke"]
    assert row["status"] == "infeasible"
    assert row["timing"] == "not timed: the nominal path is not certified"
    # a file that does not load outranks both
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: [unclosed\n")
    assert batch("bad", slow, out_of_stroke, bad) == 2
    assert _results(tmp_path / "bad")["bad"]["timing"] is None
    capsys.readouterr()


def test_resume_reads_a_results_csv_without_the_timing_column(tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["batch", NOMINAL_OK, "--out", str(out), "--workers", "0", "--method",
                 "nominal", "--no-plots"]) == 0  # fmt: skip
    csv_path = out / "results.csv"
    k = RESULT_COLUMNS.index("timing")
    lines = [line.split(",") for line in csv_path.read_text().splitlines()]
    csv_path.write_text("".join(",".join(c[:k] + c[k + 1 :]) + "\n" for c in lines))
    (row,) = read_results(csv_path)
    assert row["timing"] is None and row["certified"] is True and row["method"] == "nominal"
    assert row["wall_s"] == float(lines[1][-1])
    rc = main(["batch", NOMINAL_OK, "--out", str(out), "--workers", "0", "--resume"])
    assert rc == 0 and "1 skipped" in capsys.readouterr().out
    assert csv_path.read_text().splitlines()[0] == ",".join(RESULT_COLUMNS)
    # a header that is neither is still refused
    csv_path.write_text(",".join(RESULT_COLUMNS[:-1]) + "\n")
    with pytest.raises(InputError, match=r"not the results\.csv"):
        read_results(csv_path)


# --- verify, view, workspace ------------------------------------------------------------


@pytest.fixture(scope="module")
def solved(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("exit-codes") / "nominal-ok"
    assert main(["solve", NOMINAL_OK, "--method", "nominal", "--out", str(out)]) == 0
    return out


def test_verify_exit_codes(solved, tmp_path, capsys):
    profile = solved / "nominal_profile.csv"
    assert main(["verify", NOMINAL_OK, str(profile)]) == 0
    lines = profile.read_text().splitlines()
    k = lines[0].split(",").index("l2")
    cells = lines[40].split(",")
    cells[k] = repr(float(cells[k]) + 0.5)
    lines[40] = ",".join(cells)
    (tmp_path / "nominal_path.csv").write_text((solved / "nominal_path.csv").read_text())
    (tmp_path / "nominal_profile.csv").write_text("\n".join(lines) + "\n")
    assert main(["verify", NOMINAL_OK, str(tmp_path / "nominal_profile.csv")]) == 3
    (tmp_path / "other.csv").write_text("a,b\n1,2\n")
    assert main(["verify", NOMINAL_OK, str(tmp_path / "other.csv")]) == 2
    assert capsys.readouterr().out.count("FAIL: ") == 1


def test_view_and_workspace_exit_codes(solved, tmp_path, capsys):
    assert main(["view", str(solved), "--no-browser"]) == 0
    assert capsys.readouterr().out.strip() == str(solved / "report.html")
    assert main(["view", str(tmp_path), "--no-browser"]) == 2
    ws = ["workspace", ROBOT, "--out", str(tmp_path / "ws"), "--workers", "0", "--no-plots"]
    assert main([*ws, "--grid", "x=-10:10:3"]) == 0
    assert main([*ws, "--grid", "q=-10:10:3"]) == 2
    assert "q=-10:10:3" in capsys.readouterr().err


# --- help and bench ---------------------------------------------------------------------


def _subparsers() -> dict[str, argparse.ArgumentParser]:
    return build_parser()[1]


def test_every_option_has_help_and_shows_its_default():
    for command, parser in _subparsers().items():
        for action in parser._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            where = f"{command} {'/'.join(action.option_strings) or action.dest}"
            assert action.help, where
            takes_value = action.option_strings and action.nargs != 0
            if takes_value and not action.required:
                assert "(default: " in action.help, where
            if action.nargs == 0:  # a flag: what happens without it
                assert "(default: " in action.help, where


def test_help_of_solve_and_bench_names_the_defaults(capsys):
    for command in ("solve", "bench", "batch"):
        with pytest.raises(SystemExit) as exc:
            main([command, "--help"])
        assert exc.value.code == 0
        text = " ".join(capsys.readouterr().out.split())
        assert "issue" not in text.lower()
        if command == "bench":
            assert "(default: every benchmark at quick sizes)" in text
        else:
            assert "optimal_fast" in text and "(default: all)" in text


def test_bench_without_a_name_runs_every_benchmark_at_quick_sizes():
    from hybrid_opt_bench import BENCHMARKS, bench_plan

    assert BENCH_CHOICES == (*BENCHMARKS, "all")
    names, quick, head = bench_plan(None, False)
    assert (names, quick) == (BENCHMARKS, True)
    assert head == "bench: every benchmark at quick sizes (name one, or all, for full sizes)"
    assert bench_plan("all", False)[:2] == (BENCHMARKS, False)
    assert bench_plan("jerk", True) == (("jerk",), True, "bench: jerk at quick sizes")
    with pytest.raises(InputError, match="unknown benchmark 'kinematic'"):
        bench_plan("kinematic", True)


def test_bench_name_quick_says_what_it_runs_on_its_first_line(capsys):
    assert main(["bench", "kinematics", "--quick"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "bench: kinematics at quick sizes"
    assert lines[2].startswith("kinematics: 20000 poses")


TRACKER = re.compile(r"\bissue(?:'s|s'|\s*#?\d)", re.IGNORECASE)


def test_no_tracker_language_in_the_strings_of_the_library_and_benchmarks():
    files = sorted((ROOT / "hybrid_opt").rglob("*.py")) + sorted((ROOT / "benchmarks").glob("*.py"))
    found = []
    for path in files:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Constant) and isinstance(node.value, str):
                if TRACKER.search(node.value):
                    found.append(f"{path.relative_to(ROOT)}: {node.value[:60]!r}")
    assert not found, found
