"""The wheel: `hybrid-opt bench` runs from an installed wheel outside the checkout, with the
problem suite it carries (the library itself never imports the benchmarks)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from conftest import ROOT


@pytest.mark.slow
def test_bench_runs_from_an_installed_wheel(tmp_path):
    dist, site = tmp_path / "dist", tmp_path / "site"
    pip = [sys.executable, "-m", "pip", "-q", "--disable-pip-version-check"]
    subprocess.run(
        [*pip, "wheel", "--no-deps", "-w", str(dist), str(ROOT)],
        check=True,
        capture_output=True,
    )
    (wheel,) = dist.glob("hybrid_opt-*.whl")
    subprocess.run([*pip, "install", "--no-deps", "--target", str(site), str(wheel)], check=True)
    assert (site / "hybrid_opt_bench" / "problems" / "robots" / "default.yaml").is_file()
    env = {**os.environ, "PYTHONPATH": str(site)}
    done = subprocess.run(
        [sys.executable, "-m", "hybrid_opt.cli", "bench", "kinematics", "--quick"],
        cwd=tmp_path,  # outside the checkout: no problems/ beside it
        env=env,
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stderr
    assert "kinematics: 20000 poses" in done.stdout
    where = subprocess.run(
        [sys.executable, "-c", "import hybrid_opt_bench as b; print(b.problems_dir())"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    assert where.stdout.strip().startswith(str(site))  # the wheel's own copy


def test_library_never_imports_the_benchmarks():
    for path in (ROOT / "hybrid_opt").rglob("*.py"):
        text = path.read_text()
        if path.name == "cli.py":  # `hybrid-opt bench` loads them on demand
            text = text.replace("from hybrid_opt_bench import run_bench", "")
        assert "hybrid_opt_bench" not in text.replace("package hybrid_opt_bench", ""), path
