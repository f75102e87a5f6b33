"""The workspace command says how many workers it used and, where that is fewer than asked
for, why (a map of one chunk is computed in this process)."""

from __future__ import annotations

from conftest import PROBLEMS
from hybrid_opt.runs import run_workspace


def test_a_one_chunk_map_says_it_ran_here_of_the_workers_asked_for(tmp_path):
    grid = ["x=-10:10:3", "y=0", "z=0:20:3"]
    res = run_workspace(
        PROBLEMS / "robots" / "default.yaml", grid, tmp_path / "w", workers=2, plots=False
    )
    assert res.workers == 1 and res.requested == 2
    assert "1 worker(s) (of 2 asked for: the map is one chunk, computed here)" in res.line()


def test_no_note_when_the_workers_are_the_ones_asked_for(tmp_path):
    grid = ["x=-10:10:3", "y=0", "z=0:20:3"]
    res = run_workspace(
        PROBLEMS / "robots" / "default.yaml", grid, tmp_path / "w", workers=0, plots=False
    )
    assert res.workers == 1 and res.requested is None
    assert "asked for" not in res.line()
