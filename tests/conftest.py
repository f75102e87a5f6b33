"""Shared fixtures: the default robot, the paper's problem, one session run of the paper's
example through the pipeline, the problem suite's expected outcomes, and a ``planner``
fixture over the three planners (toppra's conftest pattern)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import strategies as st

import hybrid_opt as ho
from hybrid_opt.cli import main
from hybrid_opt.outputs._files import read_path_csv

# The suite compiles the kernels in the process that needs them (it waits for the compile),
# as it did before background compiles: a test that times or counts compiled kernels sees
# them from its first run, and no detached compile outlives the suite. The background mode
# has its own tests (tests/runtime/test_cold_start.py).
os.environ.setdefault("HYBRID_OPT_COMPILE", "now")

ROOT = Path(__file__).resolve().parent.parent
PROBLEMS = ROOT / "problems"
REFERENCE = Path(__file__).resolve().parent / "reference"

#: file -> {method: status}, from tests/suite.yaml
SUITE: dict[str, dict[str, str]] = yaml.safe_load(
    (Path(__file__).resolve().parent / "suite.yaml").read_text()
)
PLANNERS = ("nominal", "greedy", "optimal")


def read_reference(name: str) -> dict[str, np.ndarray]:
    data = np.genfromtxt(REFERENCE / name, delimiter=",", names=True)
    return {k: np.asarray(data[k]) for k in data.dtype.names}


def solve(tmp_path: Path, name: str, method: str) -> tuple[int, dict, dict]:
    """``hybrid-opt solve`` of a suite problem with one method, no figures, no profiles:
    the exit code, the method's summary and its path CSV (``path_file``: uncertified paths
    are ``<method>_path_uncertified.csv``)."""
    out = tmp_path / f"{Path(name).stem}-{method}"
    rc = main(
        [
            "solve",
            str(PROBLEMS / name),
            "--method",
            method,
            "--out",
            str(out),
            "--no-plots",
            "--no-timing",
        ]
    )
    summary = json.loads((out / "summary.json").read_text())["results"][method]
    return rc, summary, read_path_csv(out / summary["path_file"])


@pytest.fixture(scope="session")
def robot() -> ho.Robot:
    return ho.load_robot(PROBLEMS / "robots" / "default.yaml")


@pytest.fixture(scope="session")
def paper() -> ho.Problem:
    return ho.load_problem(PROBLEMS / "paper.yaml")


@pytest.fixture(scope="session")
def paper_run(paper, tmp_path_factory):
    """The paper's example, every method, timed, with figures, written once per session:
    ``(outcome, out folder, summary["results"])``."""
    out = tmp_path_factory.mktemp("paper")
    outcome = ho.run(paper, "all", out=out)
    return outcome, out, json.loads((out / "summary.json").read_text())["results"]


@pytest.fixture(params=PLANNERS)
def planner(request) -> str:
    """Each planner's method name in turn."""
    return request.param


#: any value a YAML field could hold, for the input-validation fuzz tests of the problem stage
FIELD_VALUES = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(10**6), 10**6)
    | st.floats(allow_nan=True)
    | st.text(max_size=5),
    lambda inner: (
        st.lists(inner, max_size=7) | st.dictionaries(st.text(max_size=6), inner, max_size=4)
    ),
    max_leaves=12,
)
