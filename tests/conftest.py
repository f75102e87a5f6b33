from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import hybrid_opt as ho

ROOT = Path(__file__).resolve().parent.parent
PROBLEMS = ROOT / "problems"
REFERENCE = Path(__file__).resolve().parent / "reference"


def read_reference(name: str) -> dict[str, np.ndarray]:
    data = np.genfromtxt(REFERENCE / name, delimiter=",", names=True)
    return {k: np.asarray(data[k]) for k in data.dtype.names}


@pytest.fixture(scope="session")
def robot() -> ho.Robot:
    return ho.load_robot(PROBLEMS / "robots" / "default.yaml")


@pytest.fixture(scope="session")
def paper() -> ho.Problem:
    return ho.load_problem(PROBLEMS / "paper.yaml")
