"""The optimal planner keeps the static leg forces within their caps (its lifted forces,
bounded by ``(1 - margins.force) f_max``), where the nominal path does not.

problems/payload.yaml: 139.5 N caps; the nominal path (Delta = 0.5) needs about 154 N of one
leg. Forces are recomputed here with Robot.leg_forces and the hand-built statics
(tests/_rigid_body_forces.py). Units: N.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from _rigid_body_forces import static_forces

import hybrid_opt as ho
from conftest import PROBLEMS
from hybrid_opt.certify import dense_u

PAYLOAD = ho.load_problem(PROBLEMS / "payload.yaml")
CAP = 139.5


@pytest.fixture(scope="module")
def optimal():
    return ho.plan_optimal(PAYLOAD)


def test_optimal_path_keeps_every_static_force_within_the_caps(optimal):
    assert optimal.certified, optimal.reason
    path = optimal.path
    robot, load = PAYLOAD.robot, PAYLOAD.load
    f = robot.leg_forces(path.poses, path.deltas, load)
    np.testing.assert_allclose(
        f, static_forces(robot, load, path.poses, path.deltas), rtol=1e-9, atol=1e-9
    )
    peak = float(np.abs(f).max())
    assert peak <= CAP, f"samples: max |f| {peak:.4f} N over the {CAP} N cap"
    # between the samples too (the dense check's grid)
    poses, deltas = path.curve(dense_u(len(path.u)))
    dense = float(np.abs(robot.leg_forces(poses, deltas, load)).max())
    assert dense <= CAP, dense
    # the nominal path breaks them at its samples
    nominal = ho.nominal_path(PAYLOAD)
    f_nom = np.abs(robot.leg_forces(nominal.poses, nominal.deltas, load))
    assert f_nom.max() > CAP + 10.0, f_nom.max()
    leg = int(np.argmax(f_nom.max(axis=0)))
    msg = (
        f"leg {leg + 1}: nominal {f_nom[:, leg].max():.2f} N, optimal "
        f"{np.abs(f[:, leg]).max():.2f} N"
    )
    print(msg)
    assert np.abs(f[:, leg]).max() < f_nom[:, leg].max() - 10.0, msg
    # the planner gives the tripod a larger share than the nominal Delta = 0.5 where it matters
    assert path.deltas[-1].max() < 0.5, path.deltas[-1]


def test_without_force_limits_the_optimal_path_breaks_them(optimal):
    """The force bounds are what moves the optimal path: planned with f_max removed (same
    payload), its static forces exceed the 139.5 N caps."""
    plain = PAYLOAD.replace(robot=dataclasses.replace(PAYLOAD.robot, f_max=None))
    res = ho.plan_optimal(plain)
    assert res.certified, res.reason
    f = np.abs(PAYLOAD.robot.leg_forces(res.path.poses, res.path.deltas, PAYLOAD.load))
    assert f.max() > CAP, f.max()
    assert not np.allclose(res.path.deltas, optimal.path.deltas, atol=1e-3)
    # and summary figures without force limits carry no force keys
    assert res.certificate.max_force is None
    assert "force" not in res.certificate.summary()["min_lower_bound"]
