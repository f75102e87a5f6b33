"""``--out`` checked before any planning (solve, a task's solve, batch, workspace): an
unwritable folder exits 2 at once with one line naming ``--out``, nothing written; and an
option value that starts with a minus sign (``--orientation -0.1,0,0``) is a value."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import PROBLEMS
from hybrid_opt.cli import join_negative_values, main

ROBOT = str((PROBLEMS / "robots" / "default.yaml").resolve())
SMALL_GRID = ["workspace", ROBOT, "--grid", "x=-10:10:3", "y=0", "z=0:20:3"]
COMMANDS = {
    "solve": ["solve", str(PROBLEMS / "paper.yaml")],
    "task": ["solve", str(PROBLEMS / "task_square.yaml")],
    "batch": ["batch", str(PROBLEMS / "paper.yaml"), "--workers", "0"],
    # 64,000 poses: about 2 s of evaluation in one process, so a late check would be seen
    "workspace": [*SMALL_GRID[:3], "x=-10:10:40", "y=-10:10:40", "z=0:20:40", "--workers", "0"],
}


def _unwritable(tmp_path: Path, kind: str) -> Path:
    """An ``--out`` that cannot be written: under a read-only folder (not for root, who
    may write anywhere), or under a regular file (for everyone)."""
    if kind == "read_only":
        if os.geteuid() == 0:
            pytest.skip("root writes into a read-only folder")
        parent = tmp_path / "locked"
        parent.mkdir()
        parent.chmod(0o500)
        return parent / "sub"
    blocker = tmp_path / "somefile.txt"
    blocker.write_text("not a folder\n")
    return blocker / "sub"


@pytest.mark.parametrize("kind", ["read_only", "under_a_file"])
@pytest.mark.parametrize("command", list(COMMANDS))
def test_an_unwritable_out_exits_2_before_planning(tmp_path, command, kind):
    out = _unwritable(tmp_path, kind)
    before = sorted(p.name for p in tmp_path.rglob("*"))
    argv = [sys.executable, "-m", "hybrid_opt.cli", *COMMANDS[command], "--out", str(out)]
    t0 = time.perf_counter()
    proc = subprocess.run(argv, capture_output=True, text=True, timeout=60)
    elapsed = time.perf_counter() - t0
    try:
        assert proc.returncode == 2, proc.stderr
        assert elapsed < 1.5, elapsed  # planning the paper's example alone takes longer
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1, proc.stderr
        assert lines[0].startswith(f"hybrid-opt: error: --out {out}: cannot write")
        assert proc.stdout == ""
        assert sorted(p.name for p in tmp_path.rglob("*")) == before  # nothing written
    finally:
        if out.parent.is_dir():
            out.parent.chmod(0o700)  # so that pytest can remove tmp_path


def test_an_out_that_is_a_file_is_refused_before_planning(tmp_path, capsys):
    target = tmp_path / "results.txt"
    target.write_text("mine\n")
    assert main([*SMALL_GRID, "--out", str(target), "--no-plots"]) == 2
    assert "exists and is not a directory" in capsys.readouterr().err
    assert target.read_text() == "mine\n"


def test_batch_creates_its_folder_and_solve_its_parent(tmp_path):
    from hybrid_opt.outputs import check_out

    assert check_out(tmp_path / "a" / "b", inside=True).is_dir()
    assert check_out(tmp_path / "c" / "d") == tmp_path / "c" / "d"
    assert (tmp_path / "c").is_dir() and not (tmp_path / "c" / "d").exists()


def test_a_negative_orientation_is_a_value(tmp_path):
    out = tmp_path / "ws"
    argv = [*SMALL_GRID, "--orientation", "-0.1,0,0", "--out", str(out)]
    assert main([*argv, "--no-plots", "--workers", "0"]) == 0
    grid = json.loads((out / "workspace.json").read_text())["grid"]
    assert grid["alpha"] == {"lo": -0.1, "hi": -0.1, "n": 1}
    assert grid["beta"]["lo"] == 0.0
    assert grid["x"] == {"lo": -10.0, "hi": 10.0, "n": 3}


def test_only_negative_number_values_are_joined():
    argv = ["workspace", "r.yaml", "--grid", "x=-10:10:3", "--orientation", "-0.1,0,-2e-3"]
    argv += ["--deltas", "-3", "--out", "-o", "--workers", "-.5", "--", "--x", "-1"]
    assert join_negative_values(argv) == [
        "workspace",
        "r.yaml",
        "--grid",
        "x=-10:10:3",
        "--orientation=-0.1,0,-2e-3",
        "--deltas=-3",
        "--out",
        "-o",
        "--workers=-.5",
        "--",
        "--x",
        "-1",
    ]
