"""A path that is not certified keeps its file but never under a plan's name, and never gets
a profile: ``<method>_path_uncertified.csv``, recorded in summary.json's ``path_file``."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

import hybrid_opt as ho
from conftest import PROBLEMS
from hybrid_opt.outputs import path_file_name, read_path_csv, run_files
from hybrid_opt.problem import load_task
from hybrid_opt.results import MethodRun, RunResult, Status
from hybrid_opt.runs import _pipeline as pipeline
from hybrid_opt.runs._task_run import run_task, write_task


@pytest.fixture(scope="module")
def mixed_run(tmp_path_factory):
    """The paper's example with nominal (not certified there) and optimal (certified),
    timed, with figures and views: ``(outcome, out, summary.json)``."""
    out = tmp_path_factory.mktemp("mixed") / "o"
    outcome = ho.run(ho.load_problem(PROBLEMS / "paper.yaml"), ["nominal", "optimal"], out=out)
    return outcome, out, json.loads((out / "summary.json").read_text())


def test_path_file_names():
    assert path_file_name("optimal", True) == "optimal_path.csv"
    assert path_file_name("nominal", False) == "nominal_path_uncertified.csv"
    assert path_file_name("optimal_fast", False) == "optimal_fast_path_uncertified.csv"


def test_an_uncertified_path_is_never_named_as_a_plan(mixed_run):
    outcome, out, summary = mixed_run
    assert not outcome.runs["nominal"].result.certified
    assert outcome.runs["optimal"].result.certified
    # a script that picks up the plans finds only the certified one
    assert sorted(p.name for p in out.glob("*_path.csv")) == ["optimal_path.csv"]
    assert sorted(p.name for p in out.glob("*_profile.csv")) == ["optimal_profile.csv"]
    assert not (out / "nominal_path.csv").exists()
    assert not (out / "nominal_profile.csv").exists()
    # the uncertified path is kept whole: one row per planning sample, u from 0 to 1
    kept = read_path_csv(out / "nominal_path_uncertified.csv")
    assert len(kept["u"]) == outcome.problem.samples
    assert kept["u"][0] == 0.0 and kept["u"][-1] == 1.0
    np.testing.assert_array_equal(kept["x"], outcome.runs["nominal"].result.path.poses[:, 0])
    results = summary["results"]
    assert results["nominal"]["certified"] is False
    assert results["nominal"]["path_file"] == "nominal_path_uncertified.csv"
    assert results["nominal"]["profile_file"] is None
    assert results["optimal"]["path_file"] == "optimal_path.csv"
    assert results["optimal"]["profile_file"] == "optimal_profile.csv"
    for entry in results.values():  # every recorded file is there
        for key in ("path_file", "profile_file"):
            assert entry[key] is None or (out / entry[key]).is_file()


def test_the_report_links_the_files_and_marks_the_uncertified_one(mixed_run):
    _, out, _ = mixed_run
    page = (out / "report.html").read_text(encoding="utf-8")
    nominal = page[page.index("id='files-nominal'") :].split("</li>")[0]
    assert "class='bad'" in nominal and "not a plan" in nominal
    assert 'href="nominal_path_uncertified.csv"' in nominal and "profile" not in nominal
    optimal = page[page.index("id='files-optimal'") :].split("</li>")[0]
    assert 'href="optimal_path.csv"' in optimal and 'href="optimal_profile.csv"' in optimal
    assert "not a plan" not in optimal


def test_the_pipeline_never_times_an_uncertified_path(mixed_run):
    outcome, _, _ = mixed_run
    nominal = outcome.runs["nominal"].result
    timed = pipeline.time_result(outcome.problem, nominal)
    assert timed.profile is None
    assert timed.note == "not timed: the nominal path is not certified"
    assert outcome.runs["nominal"].timing.profile is None


def test_a_profile_of_an_uncertified_path_is_refused(mixed_run, tmp_path):
    """A run whose uncertified method carries a profile (a hand-made RunResult: the pipeline
    never times one) writes nothing: no profile goes out for a path that is not certified."""
    outcome, _, _ = mixed_run
    good = outcome.runs["optimal"]
    bad = MethodRun(
        dataclasses.replace(good.result, status=Status.NOT_CERTIFIED, reason="hand-made"),
        good.metrics,
        good.timing,
    )
    forged = RunResult(outcome.problem, {"optimal": bad})
    with pytest.raises(ho.HybridOptError, match="optimal: a time profile of a path that is not"):
        run_files(forged)
    with pytest.raises(ho.HybridOptError, match="no profile is written"):
        pipeline.write(forged, tmp_path / "o", plots=False)
    assert not list((tmp_path / "o").glob("*.csv"))


@pytest.fixture(scope="module")
def square():
    task = load_task(PROBLEMS / "task_square.yaml")
    return task, run_task(task, ["nominal"], plots=False)


def test_a_certified_task_keeps_its_files(square, tmp_path):
    _, outcome = square
    assert outcome.certified("nominal")
    write_task(outcome, tmp_path / "o", plots=False)
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())["results"]["nominal"]
    assert summary["path_file"] == "nominal_path.csv"
    assert summary["profile_file"] == "nominal_profile.csv"
    prof = read_path_csv(tmp_path / "o" / "nominal_profile.csv")
    assert prof["t"][-1] == pytest.approx(summary["duration_s"], abs=1e-9)
    assert set(read_path_csv(tmp_path / "o" / "nominal_path.csv")["segment"]) == {0.0, 1.0}


def test_an_uncertified_task_gets_no_profile(square, tmp_path):
    """A task not certified for a method whose segments all carry profiles (here its first
    segment's result marked not certified, its profile kept) writes the path under the
    uncertified name and no profile."""
    task, outcome = square
    first = outcome.segments[0]
    run = first.runs["nominal"]
    marked = MethodRun(
        dataclasses.replace(run.result, status=Status.NOT_CERTIFIED, reason="hand-made"),
        dataclasses.replace(
            run.metrics, status=Status.NOT_CERTIFIED, certified=False, reason="hand-made"
        ),
        run.timing,
    )
    segments = (RunResult(first.problem, {"nominal": marked}), *outcome.segments[1:])
    forged = dataclasses.replace(outcome, segments=segments)
    assert not forged.certified("nominal") and run.timing.profile is not None
    write_task(forged, tmp_path / "o", plots=False)
    out = tmp_path / "o"
    assert sorted(p.name for p in out.glob("*.csv")) == ["nominal_path_uncertified.csv"]
    summary = json.loads((out / "summary.json").read_text())["results"]["nominal"]
    assert summary["path_file"] == "nominal_path_uncertified.csv"
    assert summary["profile_file"] is None
    rows = read_path_csv(out / "nominal_path_uncertified.csv")
    assert len(rows["u"]) == sum(s.samples for s in task.segments)
