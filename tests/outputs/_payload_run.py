"""problems/payload.yaml (a 20 kg payload, actuators rated 155 N, caps 139.5 N) run once per
session for the force views: every method, timed, no files written."""

from __future__ import annotations

from functools import cache

import hybrid_opt as ho
from conftest import PROBLEMS


@cache
def payload_outcome() -> ho.RunResult:
    """The run of payload.yaml (optimal and optimal_fast are timed, with forces)."""
    return ho.run(ho.load_problem(PROBLEMS / "payload.yaml"), "all", plots=False)
