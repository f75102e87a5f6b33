"""The tasks the task tests run (as dicts, to copy before loading): the square of
problems/task_square.yaml with dwells that are not whole periods, and a loaded task."""

from __future__ import annotations

import yaml

from conftest import PROBLEMS

SQUARE = yaml.safe_load((PROBLEMS / "task_square.yaml").read_text())
SQUARE["robot"] = str(PROBLEMS / "robots" / "default.yaml")
# a dwell that is not a whole number of periods (0.123 s at 100 Hz: held 13 periods) and
# a second stop with one too
SQUARE["waypoints"][3]["dwell"] = 0.123
SQUARE["waypoints"][4] = {"pose": SQUARE["waypoints"][4], "dwell": 0.2}
LOADED = {
    "name": "loaded-task",
    "robot": str(PROBLEMS / "robots" / "loaded.yaml"),
    "waypoints": [
        [23.694, 22.495, 35.824, 0.083, -0.203, -0.131],
        {"pose": [30, 0, 33, 0, -0.1, -0.13], "dwell": 0.05},
        [33.513, -21.623, 30.246, -0.215, -0.018, -0.127],
    ],
    "samples": 41,
    "delta": 0.5,
    "delta_bounds": [0, 1],
    "margins": {"det_hex_ratio": 0.1, "det_tri_ratio": 0.1, "stroke": 0, "force": 0.1},
    "payload": {"mass": 10, "com": [30, 0, 80], "inertia": [2.0e5, 2.0e5, 1.0e5]},
    "gravity": [0, 0, -9810],
}
