"""The workspace condition compiled whole gives the kinematics kernel's legs and ratios turned
into admissibility and margin by numpy, bit for bit, and the map takes it for large chunks."""

from __future__ import annotations

import numpy as np
import pytest

from hybrid_opt._runtime import kernel_cache
from hybrid_opt.kinematics import COMPILED_MIN
from hybrid_opt.runs import _workspace_eval, _workspace_kernel
from hybrid_opt.runs._workspace_grid import Margins


@pytest.mark.parametrize("k", [1, 7])
@pytest.mark.parametrize(
    "margins", [Margins(), Margins(det_hex_ratio=0.3, det_tri_ratio=0.05, stroke=12.5)]
)
def test_the_compiled_condition_is_the_kernel_and_numpys(robot, monkeypatch, margins, k):
    """On poses inside, near and beyond the strokes (so both verdicts and every limiting
    measure occur), ``k`` Deltas per pose (the pose's trig computed once): equal arrays of
    ok and margin, with and without the whole kernel."""
    monkeypatch.setattr(kernel_cache, "_LATER", {})
    rng = np.random.default_rng(4)
    n = 7 * 2901  # >= COMPILED_MIN, a multiple of k, a tail not a multiple of the lanes
    assert n >= COMPILED_MIN and n % 4
    poses = rng.uniform(-1, 1, (n // k, 6)) * [120, 120, 60, 0.2, 0.2, 0.3]
    poses[:, 2] += 60.0
    poses = np.repeat(poses, k, axis=0)  # pose major, k Deltas each
    deltas = rng.uniform(0, 1, (n, 3))
    assert _workspace_kernel.condition_kernel(robot, margins) is not None
    ok, margin = _workspace_eval._evaluate_flat(robot, margins, poses, deltas, k)
    monkeypatch.setattr(_workspace_eval, "condition_kernel", lambda *a: None)
    ok_ref, margin_ref = _workspace_eval._evaluate_flat(robot, margins, poses, deltas, k)
    assert 0.05 < ok.mean() < 0.95
    assert np.array_equal(ok, ok_ref) and np.array_equal(margin, margin_ref)
