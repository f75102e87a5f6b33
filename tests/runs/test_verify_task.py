"""``verify`` of a task's files: every file a task run writes passes, checked segment by
segment against each segment's own problem on one clock; an edit that breaks a limit
only between two rows of the second segment is found there (its row in the file, its
segment named); a step of the legs at a stop fails; files and problems that do not match
are refused with one line. Units: mm, rad, s."""

from __future__ import annotations

import copy
import dataclasses
import shutil

import numpy as np
import pytest
import yaml
from _csv_edits import columns as _columns
from _csv_edits import edit_cell as _edit
from _tasks import LOADED, SQUARE

import hybrid_opt as ho
from conftest import PROBLEMS
from hybrid_opt.cli import main
from hybrid_opt.errors import InputError
from hybrid_opt.problem._task import task_from_dict
from hybrid_opt.runs import run_task

RUNS = {"square": (SQUARE, ["nominal", "greedy", "optimal", "optimal_fast"]),
        "loaded": (LOADED, ["nominal", "optimal"])}  # fmt: skip


@pytest.fixture(scope="module", params=list(RUNS))
def task_out(request, tmp_path_factory):
    body, methods = RUNS[request.param]
    out = tmp_path_factory.mktemp(f"verify-{request.param}")
    task = task_from_dict(copy.deepcopy(body))
    outcome = run_task(task, methods, out=out, plots=False)
    return task, outcome, out


@pytest.fixture(scope="module")
def square_out(tmp_path_factory):
    """The square task's files (every method), for the edits below."""
    body, methods = RUNS["square"]
    out = tmp_path_factory.mktemp("verify-square-edits")
    task = task_from_dict(copy.deepcopy(body))
    outcome = run_task(task, methods, out=out, plots=False)
    return task, outcome, out


def test_every_file_a_task_run_writes_passes(task_out):
    task, outcome, out = task_out
    written = sorted(out.glob("*_path.csv")) + sorted(out.glob("*_profile.csv"))
    assert len(written) == 2 * len(outcome.methods)  # every method certified and timed
    for file in written:
        report = ho.verify(task, file)
        assert report.passed, report.lines()[0]
        names = [c.name for c in report.checks]
        for k in range(len(task.segments)):  # each segment checked as a file of its own
            assert any(n.startswith(f"{task.segment_label(k)}: ") for n in names)
        if file.name.endswith("_profile.csv"):
            replay = [c for c in report.checks if "replay: forward kinematics" in c.name]
            assert len(replay) == len(task.segments)
            assert all("summary.json" in c.detail or "splines" in c.detail or c.detail
                       for c in replay)  # fmt: skip
        else:
            assert any(n.startswith("segments meet at their stops") for n in names)


def test_a_speed_broken_only_between_two_rows_of_the_second_segment_is_found(square_out, tmp_path):
    """Leg 3's speed limit set just above its fastest row in segment 1; one set-point of
    segment 1 moved so that the speed between it and the row before exceeds the limit while
    every row's own v column holds: the failure is at that gap, numbered as in the file."""
    task, _, out = square_out
    cols = _columns(out / "optimal_profile.csv")
    seg, t, l3 = cols["segment"], cols["t"], cols["l3"]
    speed = np.diff(l3) / np.diff(t)
    inside = (seg[1:] == 1) & (seg[:-1] == 1)
    r = int(np.flatnonzero(inside)[np.argmax(np.abs(speed[inside]))])  # gap r .. r + 1
    cap = float(np.max(np.abs(cols["v3"]))) + 0.02
    v_max = np.asarray(task.segments[0].v_max, dtype=float).copy()
    v_max[2] = cap
    capped = dataclasses.replace(
        task,
        segments=tuple(
            # a_max far above: only the speed may break (the edit moves the accelerations)
            s.replace(timing={"v_max": v_max.tolist(), "a_max": (100 * s.a_max).tolist()})
            for s in task.segments
        ),
    )
    for name in ("optimal_path.csv", "summary.json", "optimal_profile.csv"):
        shutil.copy(out / name, tmp_path / name)
    assert ho.verify(capped, tmp_path / "optimal_profile.csv").passed
    delta = (np.sign(speed[r]) * (cap + 0.01) - speed[r]) * (t[r + 1] - t[r])
    _edit(out / "optimal_profile.csv", tmp_path / "optimal_profile.csv", r + 1, "l3",
          l3[r + 1] + delta)  # fmt: skip
    report = ho.verify(capped, tmp_path / "optimal_profile.csv")
    first = report.first_failure
    assert not report.passed
    assert (first.measure, first.leg, first.row) == ("speed", 3, r)
    assert first.value == pytest.approx(cap + 0.01, abs=1e-6) and first.limit == cap
    assert f"between rows {r} and {r + 1}" in first.message
    assert f"[{task.segment_label(1)}: speed under linear interpolation" in first.message


def test_a_step_of_the_legs_at_a_stop_fails(square_out, tmp_path):
    """Segment 1's first path row with leg 1 moved 0.01 mm: the segments no longer meet;
    that is the first failure (between the two segments' rows)."""
    task, _, out = square_out
    cols = _columns(out / "nominal_path.csv")
    first_row = int(np.flatnonzero(cols["segment"] == 1)[0])
    _edit(out / "nominal_path.csv", tmp_path / "nominal_path.csv", first_row, "l1",
          cols["l1"][first_row] + 0.01)  # fmt: skip
    report = ho.verify(task, tmp_path / "nominal_path.csv")
    first = report.first_failure
    assert not report.passed
    assert (first.measure, first.leg, first.row) == ("stop_jump", 1, first_row - 1)
    assert first.value == pytest.approx(0.01, abs=1e-9)


def test_files_and_problems_that_do_not_match_are_refused(square_out, tmp_path, capsys):
    task, _, out = square_out
    task_file = tmp_path / "t.yaml"
    task_file.write_text(yaml.safe_dump(copy.deepcopy(SQUARE)))
    # a task's CSV against a single problem
    assert main(["verify", str(PROBLEMS / "paper.yaml"), str(out / "nominal_path.csv")]) == 2
    err = capsys.readouterr().err
    assert "a task's CSV" in err and err.count("\n") == 1
    # a single problem's CSV against a task
    lines = (out / "nominal_path.csv").read_text().splitlines()
    single = tmp_path / "single.csv"
    single.write_text("\n".join(",".join(x.split(",")[1:]) for x in lines) + "\n")
    assert main(["verify", str(task_file), str(single)]) == 2
    assert "no 'segment' column" in capsys.readouterr().err
    # a segment the task does not have
    bad = tmp_path / "nominal_path.csv"
    _edit(out / "nominal_path.csv", bad, 3, "segment", 5)
    with pytest.raises(InputError, match=r"row 3 \(line 5\), column segment: 5 is not a segment"):
        ho.verify(task, bad)
