"""The one pipeline: planner registry, run, timing outcomes and staged writing."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

import hybrid_opt as ho
from conftest import PROBLEMS, ROOT
from hybrid_opt.cli import main
from hybrid_opt.runs import _pipeline as pipeline


def test_methods_for_expands_all(paper):
    assert ho.planners.methods_for(paper) == ["nominal", "greedy", "optimal", "optimal_fast"]
    fast = paper.replace(objective="fast")
    assert ho.planners.methods_for(fast, "all") == ["nominal", "greedy", "optimal"]
    assert ho.planners.methods_for(paper, ["optimal", "greedy", "optimal"]) == ["optimal", "greedy"]
    with pytest.raises(ho.planners.UnknownMethodError, match="unknown method 'best'"):
        ho.planners.methods_for(paper, "best")
    assert issubclass(ho.planners.UnknownMethodError, ho.InputError)


def test_run_writes_what_it_returns(paper_run, paper):
    outcome, out, summary = paper_run
    assert list(outcome.runs) == ["nominal", "greedy", "optimal", "optimal_fast"]
    for method, r in outcome.runs.items():
        assert r.result.method == method
        written = json.loads(json.dumps(r.summary(), default=str))
        assert summary[method]["status"] == written["status"] == str(r.result.status)
        # a path that is not certified is kept, never under a plan's name
        name = f"{method}_path.csv" if r.result.certified else f"{method}_path_uncertified.csv"
        assert summary[method]["path_file"] == name and (out / name).is_file()
        assert (out / f"{method}_path.csv").is_file() is r.result.certified
        timed = r.timing.profile is not None
        assert (out / f"{method}_profile.csv").is_file() is timed
        assert summary[method]["timing"] == ("ok" if timed else r.timing.note)
    assert outcome.runs["nominal"].timing.note.startswith("not timed: the nominal path")
    assert {p.name for p in out.glob("*.png")} == {
        "platforms.png",
        "delta.png",
        "measures.png",
        "profiles.png",
    }


def test_no_timing_keeps_null_durations(tmp_path):
    problem = ho.load_problem(PROBLEMS / "nominal_ok.yaml")
    outcome = pipeline.run(problem, "nominal", timing=False, out=tmp_path / "o", plots=False)
    s = json.loads((tmp_path / "o" / "summary.json").read_text())["results"]["nominal"]
    assert s["duration_s"] is None and "timing" not in s
    assert outcome.runs["nominal"].timing.attempted is False
    assert not list((tmp_path / "o").glob("*_profile.csv"))


def test_internal_errors_exit_with_their_code(tmp_path, monkeypatch, capsys):
    """main returns the exception's exit_code: a TimingError escaping the pipeline is an
    internal error (1), not 'not certified' (3), on one line."""

    def broken(*args, **kwargs):
        raise ho.TimingError("toppra exploded")

    monkeypatch.setattr(ho.runs, "run", broken)  # the command calls the door
    rc = main(["solve", str(PROBLEMS / "nominal_ok.yaml"), "--out", str(tmp_path / "o")])
    assert rc == ho.TimingError.exit_code == 1
    err = capsys.readouterr().err
    assert err.strip() == "hybrid-opt: TimingError: toppra exploded"


def test_readme_api_snippet_runs(monkeypatch):
    """The README's Python API example, run as it is written (from the checkout's root)."""
    text = (ROOT / "README.md").read_text()
    section = text[text.index("## Python API") :]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    monkeypatch.chdir(ROOT)
    namespace: dict = {}
    exec(compile(code, "README.md", "exec"), namespace)
    assert namespace["result"].certified
    assert namespace["profile"].duration_s > 0
    assert Path(ROOT / "problems" / "paper.yaml").is_file()
