"""Every planner on every problem of the suite reaches the outcome tests/suite.yaml holds, and
every certified path passes an independent re-check from its CSV alone."""

from __future__ import annotations

import numpy as np
import pytest

import hybrid_opt as ho
from conftest import PROBLEMS, SUITE, solve
from hybrid_opt.testing import assert_csv_certified


def test_suite_lists_every_problem():
    assert sorted(SUITE) == sorted(p.name for p in PROBLEMS.glob("*.yaml"))


@pytest.mark.parametrize("name", sorted(SUITE))
def test_suite_outcomes(tmp_path, planner, name):
    expected = SUITE[name][planner]
    rc, summary, csv = solve(tmp_path, name, planner)
    assert summary["status"] == expected, summary["reason"]
    assert rc == (0 if expected == "certified" else 3)
    assert summary["certified"] is (expected == "certified")
    if "segments" in summary:  # a task: re-checked segment by segment in tests/problem/test_task.py
        assert all(seg["certified"] for seg in summary["segments"]) is (expected == "certified")
        return
    if expected != "certified":
        assert summary["reason"]
        if expected == "infeasible":
            assert summary["reason"].startswith("proven infeasible")
        return
    problem = ho.load_problem(PROBLEMS / name)
    out = tmp_path / f"{name[:-5]}-{planner}" / f"{planner}_path.csv"
    chk = assert_csv_certified(problem, out, summary)
    # rest to rest, start and goal kept
    assert csv["x"][0] == pytest.approx(problem.start[0])
    assert csv["x"][-1] == pytest.approx(problem.goal[0])
    if planner != "optimal":
        # the summary reports what the re-check finds (its grid is the same density)
        assert summary["min_stroke_margin"] == pytest.approx(chk["min_stroke"], abs=1e-9)
        assert summary["min_det_hex_ratio"] == pytest.approx(chk["min_hex"], abs=1e-9)
        assert summary["max_offset"] == pytest.approx(chk["max_offset"], abs=1e-9)
    else:
        assert isinstance(summary["ipopt_status"], str) and summary["iterations"] > 0
        assert np.asarray(summary["c_off"]).shape[1] == 3
