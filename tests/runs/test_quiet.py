"""Quiet for expected outcomes: a reason shared by every method is printed once, a view that
cannot exist is skipped without a word (summary.json's ``views`` says so), and a view that
fails to draw is still printed, once."""

from __future__ import annotations

import json

import hybrid_opt as ho
from conftest import PROBLEMS
from hybrid_opt.cli import main
from hybrid_opt.outputs import reason_lines


def test_an_infeasible_problem_says_its_reason_once(tmp_path, capsys):
    out = tmp_path / "o"
    rc = main(["solve", str(PROBLEMS / "yaw_infeasible.yaml"), "--out", str(out)])
    assert rc == 3
    cap = capsys.readouterr()
    summary = json.loads((out / "summary.json").read_text())
    results = summary["results"]
    assert list(results) == ["nominal", "greedy", "optimal", "optimal_fast"]
    reason = results["optimal"]["reason"]
    assert reason.startswith("proven infeasible: det_hex_ratio changes sign")
    assert {r["reason"] for r in results.values()} == {reason}  # every method's, the same
    text = cap.out + cap.err
    assert text.count(reason) == 1
    assert f"nominal, greedy, optimal, optimal_fast: infeasible: {reason}" in cap.out
    assert "view not drawn" not in text and cap.err == ""
    assert summary["views"] == {
        "animation.html": "skipped: no timed path",
        "report.html": "written",
    }
    # the placeholder keeps an earlier run's animation from standing beside this report
    assert "no method has a timed path" in (out / "animation.html").read_text()
    page = (out / "report.html").read_text()
    assert "No animation: no method has a timed path." in page and "view-problems" not in page


def test_an_untimed_run_is_quiet_and_says_so_in_the_summary(tmp_path, capsys):
    out = tmp_path / "o"
    args = ["solve", str(PROBLEMS / "nominal_ok.yaml"), "--method", "nominal", "--out", str(out)]
    assert main([*args, "--no-timing"]) == 0
    cap = capsys.readouterr()
    assert cap.err == "" and "view not drawn" not in cap.out
    summary = json.loads((out / "summary.json").read_text())
    assert summary["views"]["animation.html"] == "skipped: no timed path"
    assert summary["results"]["nominal"]["path_file"] == "nominal_path.csv"
    assert summary["results"]["nominal"]["profile_file"] is None


def test_no_plots_records_the_views_as_skipped(tmp_path):
    problem = ho.load_problem(PROBLEMS / "nominal_ok.yaml")
    ho.run(problem, ["nominal"], timing=False, out=tmp_path / "o", plots=False)
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["views"] == {
        "animation.html": "skipped: no plots",
        "report.html": "skipped: no plots",
    }


def test_a_view_that_fails_is_printed_once_and_recorded(tmp_path, monkeypatch, capsys):
    import hybrid_opt.outputs._views

    def broken(*args, **kwargs):
        raise RuntimeError("the GPU ran away")

    monkeypatch.setattr(hybrid_opt.outputs._views, "write_animation", broken)
    out = tmp_path / "o"
    args = ["solve", str(PROBLEMS / "nominal_ok.yaml"), "--method", "nominal", "--out", str(out)]
    assert main(args) == 0
    err = capsys.readouterr().err
    assert err == "hybrid-opt: view not drawn: animation.html: RuntimeError: the GPU ran away\n"
    views = json.loads((out / "summary.json").read_text())["views"]
    assert views == {
        "animation.html": "not drawn: RuntimeError: the GPU ran away",
        "report.html": "written",
    }
    page = (out / "report.html").read_text()
    assert "No animation: it could not be drawn (below)." in page and "view-problems" in page


def test_reason_lines_group_methods_by_reason():
    leg = {"certified": False, "status": "not_certified", "reason": "leg 3 at u = 0.5"}
    summaries = {
        "nominal": leg,
        "greedy": {"certified": True, "status": "certified", "reason": "", "timing": "ok"},
        "optimal": {"certified": False, "status": "failed", "reason": "IPOPT: infeasible"},
        "optimal_fast": dict(leg),
        "spare": {"certified": True, "status": "certified", "reason": "", "timing": "not timed: x"},
        "untried": {"certified": True, "status": "certified", "reason": ""},
    }
    assert reason_lines(summaries) == [
        "nominal, optimal_fast: not_certified: leg 3 at u = 0.5",
        "optimal: failed: IPOPT: infeasible",
        "spare: not timed: x",
    ]
