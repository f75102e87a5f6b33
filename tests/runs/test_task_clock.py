"""A task's profile on the control clock, its integer segment column, its filled table."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest
from _tasks import LOADED, SQUARE

from hybrid_opt.outputs import comparison_rows
from hybrid_opt.outputs._files import read_path_csv
from hybrid_opt.problem._task import task_from_dict
from hybrid_opt.runs._task_run import _clock_ticks, run_task


@pytest.fixture(scope="module", params=["square", "loaded"])
def task_run(request, tmp_path_factory):
    out = tmp_path_factory.mktemp(request.param)
    task = task_from_dict(copy.deepcopy(SQUARE if request.param == "square" else LOADED))
    outcome = run_task(task, ["nominal"], out=out, plots=False)
    assert outcome.certified("nominal")
    return task, outcome, out


def test_every_row_is_on_the_clock_one_row_a_tick(task_run):
    """t = k / rate for every row (1e-9 s), and the ticks are 0, 1, 2, ... with none
    missing or repeated: the segments, each stop's landing tick and the dwells."""
    task, _outcome, out = task_run
    rate = task.segments[0].timing.rate_hz
    t = read_path_csv(out / "nominal_profile.csv")["t"]
    ticks = np.rint(t * rate)
    assert np.max(np.abs(t - ticks / rate)) < 1e-9
    np.testing.assert_array_equal(ticks, np.arange(len(t)))
    summary = json.loads((out / "summary.json").read_text())["results"]["nominal"]
    assert summary["duration_s"] == pytest.approx(t[-1], abs=1e-12)
    exact = sum(p["duration_s"] for p in summary["segments"]) + sum(task.dwells)
    # each stop lands on the next tick and each dwell rounds up: less than a period each
    assert 0 <= t[-1] - exact < (len(task.segments) + len(task.dwells)) / rate
    assert summary["dwell_s"] == sum(_clock_ticks(d, rate) for d in task.dwells) / rate


def test_each_segment_moves_as_its_own_profile_shifted_by_whole_periods(task_run):
    """The rows of segment k (but its landing row) are its profile's rows, t shifted by a
    whole number of periods; the landing row is at rest with the stop's legs, less than a
    period after the segment's exact end; a dwell holds those legs for whole periods."""
    task, outcome, out = task_run
    rate = task.segments[0].timing.rate_hz
    prof = read_path_csv(out / "nominal_profile.csv")
    names = [n for n in prof if n != "segment"]
    table = np.column_stack([prof[n] for n in names])
    legs = slice(names.index("l1"), names.index("l9") + 1)
    rates = slice(names.index("v1"), names.index("a9") + 1)
    for k, seg in enumerate(outcome.segments):
        own = seg.runs["nominal"].timing.profile.table()[:, : len(names)]
        rows = table[prof["segment"] == k]
        moving = rows[(rows[:, 1] > 0) & (rows[:, 1] < 1)]  # u inside the segment
        inner = own[1:-1]
        assert len(moving) == len(inner) > 10
        shift = (moving[:, 0] - inner[:, 0]) * rate
        assert np.ptp(shift) < 1e-6 and abs(shift[0] - round(shift[0])) < 1e-6
        np.testing.assert_allclose(moving[:, 1:], inner[:, 1:], rtol=0, atol=1e-12)
        # the landing row: the first at u = 1, at rest, within one period of the exact end
        at_stop = rows[rows[:, 1] == 1]
        landing = at_stop[0]
        end = shift[0] / rate + own[-1, 0]
        assert 0 <= landing[0] - end < 1 / rate
        np.testing.assert_allclose(landing[legs], own[-1, legs], atol=1e-12)
        assert np.all(landing[rates] == 0)
        held = _clock_ticks(task.dwells[k + 1], rate)
        assert len(at_stop) == 1 + held
        assert np.all(at_stop[:, legs] == landing[legs])


def test_the_segment_column_is_an_integer(task_run):
    _task, _outcome, out = task_run
    for name in ("nominal_profile.csv", "nominal_path.csv"):
        lines = (out / name).read_text().splitlines()
        assert lines[0].startswith("segment,")
        first = {line.split(",", 1)[0] for line in lines[1:]}
        assert first == {"0", "1"}, name
        assert "." in lines[1].split(",")[1]  # the other columns stay floats


def test_the_task_table_is_filled_from_summary_json(task_run):
    """Every cell of the task's table is a figure of its summary.json (no '-' where each
    segment has one): the reference durations are the segments' summed plus the dwells."""
    _task, _outcome, out = task_run
    summary = json.loads((out / "summary.json").read_text())["results"]
    (_methods, rows) = comparison_rows(summary)
    cells = {label: c[0] for label, c in rows}
    s = summary["nominal"]
    # a '-' only where the segments have none either (the nominal path has no objective)
    (_, first) = comparison_rows({"nominal": s["segments"][0]})
    blank = {label for label, c in first if c[0] == "-"}
    assert {label for label, c in cells.items() if c == "-"} == blank == {"objective"}
    assert cells["duration (s)"] == f"{s['duration_s']:.3f}"
    assert cells["time law"] == "TOPP-RA"
    for label, key in (
        ("naive duration (s)", "duration_naive_s"),
        ("lower bound (s)", "duration_lower_bound_s"),
    ):
        total = sum(p[key] for p in s["segments"]) + s["dwell_s"]
        assert cells[label] == f"{total:.3f}" == f"{s[key]:.3f}"
    assert (
        cells["min stroke margin (mm)"]
        == f"{min(p['min_stroke_margin'] for p in s['segments']):.3f}"
    )
    if "max_force_ratio" in s:
        assert (
            cells["max force / f_max"] == f"{max(p['max_force_ratio'] for p in s['segments']):.3f}"
        )
        low = min(p["certificate"]["min_lower_bound"]["force"] for p in s["segments"])
        assert cells["force reserve (N)"] == f"{low:.1f}"
