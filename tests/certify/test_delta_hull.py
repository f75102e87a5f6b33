"""Delta within delta_bounds proven by the convex hull of control points: the B-spline's
control points per knot span, the Bernstein coefficients of any piecewise polynomial."""

from __future__ import annotations

import numpy as np
import pytest

import hybrid_opt.certify._certificate as certificate
from conftest import PROBLEMS
from hybrid_opt.certify._certificate import _delta_unproven, dense_u
from hybrid_opt.certify._delta_hull import (
    bernstein_range,
    control_point_range,
    hull_within,
)
from hybrid_opt.kinematics import DELTA_SLACK
from hybrid_opt.paths import ClampedCubic, PPolyPiece, SplineFunction, bspline_basis
from hybrid_opt.planners import _optimal_nlp
from hybrid_opt.planners._optimal import plan_optimal, spline_path
from hybrid_opt.problem import load_problem
from hybrid_opt.problem._loading import problem_from_dict

PAPER = load_problem(PROBLEMS / "paper.yaml")  # delta_bounds [0, 1], 101 samples

#: Delta rising to its upper bound 1 at u = 1, the last control point exactly on it
TOUCHING = np.array([[0.5], [0.55], [0.62], [0.7], [0.8], [0.9], [0.97], [1.0]])


def _interval_only(monkeypatch) -> None:
    """The interval enclosure alone, without the hull."""
    monkeypatch.setattr(
        certificate, "hull_within", lambda piece, a, b, bounds: np.zeros(len(a), dtype=bool)
    )


def _grid(path):
    u = dense_u(len(path.u))
    edges = np.union1d(u, path.enclosure.breakpoints)
    return edges[:-1], edges[1:]


def test_delta_touching_its_bound_at_a_control_point_is_proven_by_the_hull(monkeypatch):
    path = spline_path(PAPER, TOUCHING, np.zeros((8, 3)))
    a, b = _grid(path)
    # the interval enclosure of the last span overshoots the bound by far more than the slack
    val, _ = path.enclosure.delta.enclose(a, b)
    assert val.hi.max() > 1.0 + 1e-6
    hull = hull_within(path.enclosure.delta, a, b, PAPER.delta_bounds)
    assert hull.all()
    lo, hi = control_point_range(path.enclosure.delta, a, b)
    assert hi.max() == 1.0 and lo.min() == 0.5  # the control points themselves, no rounding
    assert _delta_unproven(PAPER, path, dense_u(len(path.u))) == []
    _interval_only(monkeypatch)
    runs = _delta_unproven(PAPER, path, dense_u(len(path.u)))
    assert runs and runs[-1][1] == 1.0 and runs[0][0] > 0.9


def test_a_control_point_outside_the_bound_is_not_proven():
    c = TOUCHING.copy()
    c[4, 0] = 1.3  # the spline goes above 1 around the spans where c[4] acts
    path = spline_path(PAPER, c, np.zeros((8, 3)))
    u = dense_u(len(path.u))
    runs = _delta_unproven(PAPER, path, u)
    f = SplineFunction(c)
    over = u[f(u)[:, 0] > 1.0 + DELTA_SLACK]
    assert len(over) > 0
    # every u where the spline is above the bound lies in an unproven run
    assert all(any(lo <= x <= hi for lo, hi in runs) for x in over)
    a, b = _grid(path)
    _, hi = control_point_range(path.enclosure.delta, a, b)
    # c[4] acts on the knot spans 4..7 of the clamped cubic (u in [1/5, 1] for 8 points)
    basis = bspline_basis(0.5 * (a + b), 8)
    acts = basis[:, 4] > 0
    assert np.all(hi[acts, 0] == 1.3)
    assert np.all(hi[b < 0.2, 0] < 1.3)  # off the closed support [1/5, 1] of B_4
    # no interval holding a u above the bound is proven (not by the control points, whose
    # hull reaches 1.3, nor by the Bernstein fallback)
    above = np.array([np.any((over >= x) & (over <= y)) for x, y in zip(a, b, strict=True)])
    proven = hull_within(path.enclosure.delta, a, b, PAPER.delta_bounds)
    assert above.sum() > 10 and not proven[above].any()
    assert proven[~acts].all()  # where c[4] does not act, the other points prove it


def test_control_point_range_covers_every_basis_function_that_acts():
    rng = np.random.default_rng(7)
    for n in (4, 5, 9, 16):
        c = rng.uniform(0.0, 1.0, (n, 3))
        piece = PPolyPiece.from_control_points(c)
        a = np.sort(rng.uniform(0.0, 1.0, 40))
        b = np.minimum(a + rng.uniform(0.0, 0.3, 40), 1.0)
        a = np.concatenate([a, np.linspace(0, 1, n - 2)])  # intervals starting at the knots
        b = np.concatenate([b, np.linspace(0, 1, n - 2)])
        lo, hi = control_point_range(piece, a, b)
        first, last = piece.control.active(a, b)
        for i in range(len(a)):
            uu = np.linspace(a[i], b[i], 64)
            used = np.flatnonzero(np.any(bspline_basis(uu, n) > 0, axis=0))
            assert first[i] <= used.min() and used.max() <= last[i]
            assert last[i] - first[i] <= 2 * 3 + 1  # one span, or two at a knot, at most
            v = SplineFunction(c)(uu)
            assert np.all(v >= lo[i]) and np.all(v <= hi[i])


def test_a_control_point_outside_with_the_spline_inside_falls_back_to_bernstein():
    c = np.array([0.5, 0.6, 0.9, 1.02, 0.9, 0.6, 0.5])  # peak 0.98 at u = 1/2
    piece = PPolyPiece.from_control_points(c)
    u = np.linspace(0, 1, 201)
    a, b = u[:-1], u[1:]
    assert SplineFunction(c)(u).max() < 1.0
    _, hi = control_point_range(piece, a, b)
    assert (hi[:, 0] > 1.0).sum() > 0  # the control points alone do not prove it
    assert hull_within(piece, a, b, (0.0, 1.0)).all()


def test_bernstein_proves_a_cubic_touching_its_bound_where_interval_horner_does_not():
    # the C2 spline of the greedy samples: a peak at exactly 1.0 with zero slope at u = 1/2
    spline = ClampedCubic([0.0, 0.25, 0.5, 0.75, 1.0], [[0.4], [0.7], [1.0], [0.7], [0.4]])
    piece = PPolyPiece.from_ppoly(spline)
    u = np.linspace(0.0, 1.0, 1001)
    a, b = u[:-1], u[1:]
    val, _ = piece.enclose(a, b)
    assert val.hi.max() > 1.0 + DELTA_SLACK  # interval Horner leaves it unproven
    assert control_point_range(piece, a, b) is None  # not a B-spline of known control points
    assert hull_within(piece, a, b, (0.0, 1.0)).all()
    # sound: the enclosure contains the spline
    enc = bernstein_range(piece, a, b)
    for i in range(0, len(a), 50):
        v = spline(np.linspace(a[i], b[i], 33))
        assert np.all(v >= enc.lo[i]) and np.all(v <= enc.hi[i])
    # a bound just below the peak is not proven (a breach, found at a midpoint)
    assert not hull_within(piece, a, b, (0.0, 1.0 - 1e-6)).all()


@pytest.fixture(scope="module")
def near_bound():
    """A per-freedom optimal path whose Delta rides on its lower bound 0.1 (a random
    motion)."""
    return problem_from_dict(
        {
            "name": "near-bound",
            "robot": "robots/default.yaml",
            "start": [-0.983, -14.8051, -5.3568, -0.0119, -0.0256, -0.0206],
            "goal": [-19.2195, 110.9427, 44.2405, 0.2701, -0.2817, -0.2603],
            "samples": 101,
            "delta": 0.5,
            "delta_bounds": [0.1, 0.7],
            "margins": {"det_hex_ratio": 0.1, "det_tri_ratio": 0.1, "stroke": 0},
            "detour": {"max_offset": 20},
            "optimal": {"delta_per_freedom": True},
        },
        base_dir=PROBLEMS,
    )


def test_per_freedom_optimal_keeps_its_control_points_within_bounds(near_bound, monkeypatch):
    result = plan_optimal(near_bound)
    assert result.certified, result.reason
    control = result.path.enclosure.delta.control
    assert control.points.shape[1] == 3  # one column per freedom
    lo, hi = near_bound.delta_bounds
    assert control.points.min() >= lo and control.points.max() <= hi
    assert np.isclose(control.points.min(), lo, atol=1e-6)  # Delta rides on the bound
    # the NLP's variable bounds (lbx, ubx) on c_delta are delta_bounds, per freedom
    nlps = [n for n in _optimal_nlp._CACHE.values() if n.st.per_freedom]
    assert nlps
    for nlp in nlps:
        bounds = nlp.declaration.bounds(near_bound)
        lower = nlp.declaration.unpack(bounds["lbx"])["c_delta"]
        upper = nlp.declaration.unpack(bounds["ubx"])["c_delta"]
        assert lower.shape == (nlp.st.n_delta, 3)
        assert np.all(lower == lo) and np.all(upper == hi)
    # the interval proof alone leaves the end of that path unproven
    _interval_only(monkeypatch)
    runs = _delta_unproven(near_bound, result.path, dense_u(len(result.path.u)))
    assert runs and runs[-1][1] == 1.0
