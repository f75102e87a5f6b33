"""Path enclosures (hybrid_opt.paths) and proofs (hybrid_opt.certify): every enclosure
contains densely sampled values and derivatives, no lower bound exceeds a sampled minimum,
clean paths are proven, a hidden micrometre dip is not, narrow Delta windows are found and
Fichter's singularity is proven to flip the sign of det H."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.interpolate import BSpline, CubicSpline
from scipy.optimize import minimize_scalar

import hybrid_opt as ho
from hybrid_opt.certify._delta_set import delta_admissible_set
from hybrid_opt.certify._path_proof import prove_path
from hybrid_opt.certify._sign_proof import prove_ratio_negative
from hybrid_opt.paths._enclosure import PathEnclosure
from hybrid_opt.paths._exact_bspline import clamped_uniform_knots
from hybrid_opt.paths._pieces import BumpPiece, ConstantPiece, PPolyPiece, septic_enclosure

ROOT = Path(__file__).resolve().parents[2]
ROBOT = ho.load_robot(str(ROOT / "problems/robots/default.yaml"))
LONG = ho.load_robot(str(ROOT / "problems/robots/long_stroke.yaml"))
P0 = np.array([10.0, 10.0, 10.0, 0.0, 0.0, 0.0])
P1 = np.array([100.0, 80.0, 110.0, 0.15, 0.25, 0.0])
LIMITS = {"lo_legs": ROBOT.leg_min, "hi_legs": ROBOT.leg_max, "eps_hex": 0.1, "eps_tri": 0.1}
SAMPLES = np.linspace(0.0, 1.0, 101)
EDGES = np.linspace(0.0, 1.0, 1001)  # 10 certification intervals per sample interval


def _random_intervals(rng, n=60):
    """Intervals of [0, 1]: narrow, wide, across breakpoints, and points on breakpoints."""
    a = rng.uniform(0.0, 1.0, n)
    w = 10.0 ** rng.uniform(-5, -0.5, n)
    b = np.minimum(a + w, 1.0)
    knots = np.array([0.0, 0.2, 0.25, 0.5, 0.6, 1.0])
    return np.concatenate([a, [0.0, 0.0], knots]), np.concatenate([b, [1.0, 0.3], knots])


def _check_piece(piece, f, df, rng, tol=1e-12, kinks=False):
    """Enclosures of a piece over random intervals contain f and df at dense points (for a
    function with kinks, df only at points inside the intervals, where it is defined)."""
    a, b = _random_intervals(rng)
    val, der = piece.enclose(a, b)
    t = np.linspace(0.0, 1.0, 41)
    for i in range(len(a)):
        u = np.clip(a[i] + (b[i] - a[i]) * t, a[i], b[i])
        v = np.asarray(f(u)).reshape(len(u), -1)
        scale_v = tol * (1 + np.abs(v))
        assert np.all(val.lo[i] - scale_v <= v) and np.all(v <= val.hi[i] + scale_v), i
        if kinks:
            u = u[(u > a[i]) & (u < b[i])]
            if len(u) == 0:
                continue
        d = np.asarray(df(u)).reshape(len(u), -1)
        scale_d = tol * (1 + np.abs(d))
        assert np.all(der.lo[i] - scale_d <= d) and np.all(d <= der.hi[i] + scale_d), i


# --- enclosures ------------------------------------------------------------------------------


def test_septic_enclosure_contains_the_blend():
    rng = np.random.default_rng(0)
    a, b = _random_intervals(rng)
    s, ds = septic_enclosure(a, b)
    for i in range(len(a)):
        u = np.linspace(a[i], b[i], 51)
        sv, dv, _, _ = ho.septic(u)  # rounded: 1 + 5e-15 at u = 1
        assert np.all(s.lo[i] <= sv + 1e-13) and np.all(sv <= s.hi[i] + 1e-13)
        assert np.all(ds.lo[i] <= dv + 1e-13) and np.all(dv <= ds.hi[i] + 1e-13)
    # monotone blend: a narrow interval gives a narrow enclosure
    s, _ = septic_enclosure([0.5], [0.5 + 1e-6])
    assert s.hi[0] - s.lo[0] < 3e-6


def test_constant_piece():
    piece = ConstantPiece([0.25, 0.3, 0.35])
    val, der = piece.enclose([0.1, 0.5], [0.2, 0.5])
    assert val.shape == (2, 3) and np.all(val.lo == val.hi)
    assert np.all(der.lo == 0.0) and np.all(der.hi == 0.0)


def test_linear_piece_contains_np_interp_and_its_slopes():
    rng = np.random.default_rng(1)
    values = np.cumsum(rng.normal(size=(101, 3)), axis=0)
    piece = PPolyPiece.linear(SAMPLES, values)

    def f(u):
        return np.column_stack([np.interp(u, SAMPLES, values[:, j]) for j in range(3)])

    def df(u):
        k = np.clip(np.searchsorted(SAMPLES, u, side="right") - 1, 0, 99)
        return (values[k + 1] - values[k]) / (SAMPLES[k + 1] - SAMPLES[k])[:, None]

    # the derivative at a kink is one of its one-sided values; the enclosure holds both
    _check_piece(piece, f, df, rng, tol=1e-9, kinks=True)
    # across a sample point the derivative enclosure is the hull of both slopes
    _, der = piece.enclose([0.495], [0.505])
    s1, s2 = df(np.array([0.4975]))[0], df(np.array([0.5025]))[0]
    assert np.all(der.lo[0] <= np.minimum(s1, s2) + 1e-9)
    assert np.all(np.maximum(s1, s2) - 1e-9 <= der.hi[0])


def test_cubic_spline_piece_contains_the_spline():
    rng = np.random.default_rng(2)
    values = np.cumsum(rng.normal(size=(101, 3)), axis=0)
    cs = CubicSpline(SAMPLES, values, bc_type="clamped")
    piece = PPolyPiece.from_ppoly(cs)
    _check_piece(piece, cs, lambda u: cs(u, 1), rng, tol=1e-9)


@pytest.mark.parametrize("n_ctrl, k", [(8, 1), (8, 3), (10, 3), (4, 1)])
def test_bspline_piece_contains_the_spline(n_ctrl, k):
    rng = np.random.default_rng(n_ctrl + k)
    c = rng.uniform(0.0, 1.0, (n_ctrl, k))
    spl = BSpline(clamped_uniform_knots(n_ctrl), c, 3, extrapolate=True)
    piece = PPolyPiece.from_control_points(c)
    _check_piece(piece, spl, spl.derivative(), rng, tol=1e-12)
    # the exact conversion leaves intervals of a few ulps, not of the rounding of scipy's
    assert np.max(piece.coeffs.hi - piece.coeffs.lo) < 1e-12
    # the optimal planner's knots are these
    try:
        from hybrid_opt.paths._splines import knots
    except ImportError:  # moved by a refactor: the scipy reference above still holds
        return
    np.testing.assert_array_equal(knots(n_ctrl), clamped_uniform_knots(n_ctrl))


def test_bump_piece_contains_the_offset():
    rng = np.random.default_rng(5)
    c = rng.uniform(-20.0, 20.0, (10, 3))
    spl = BSpline(clamped_uniform_knots(10), c, 3, extrapolate=True)
    dspl = spl.derivative()
    piece = BumpPiece(PPolyPiece.from_control_points(c))

    def f(u):
        return (256 * (u * (1 - u)) ** 4)[:, None] * spl(u)

    def df(u):
        phi = 256 * (u * (1 - u)) ** 4
        dphi = 1024 * (u * (1 - u)) ** 3 * (1 - 2 * u)
        return dphi[:, None] * spl(u) + phi[:, None] * dspl(u)

    _check_piece(piece, f, df, rng, tol=1e-10)


def test_path_enclosure_contains_the_path():
    rng = np.random.default_rng(6)
    c_off = rng.uniform(-15.0, 15.0, (10, 3))
    c_delta = rng.uniform(0.2, 0.6, (8, 1))
    off = BSpline(clamped_uniform_knots(10), c_off, 3)
    dl = BSpline(clamped_uniform_knots(8), c_delta, 3)
    path = PathEnclosure(
        P0,
        P1,
        PPolyPiece.from_control_points(c_delta),
        BumpPiece(PPolyPiece.from_control_points(c_off)),
    )
    a, b = _random_intervals(rng)
    box = path.enclose(a, b)
    for i in range(len(a)):
        u = np.linspace(a[i], b[i], 31)
        phi = 256 * (u * (1 - u)) ** 4
        dphi = 1024 * (u * (1 - u)) ** 3 * (1 - 2 * u)
        q = np.hstack([ho.nominal_poses(P0, P1, u), np.repeat(dl(u), 3, axis=1)])
        q[:, :3] += phi[:, None] * off(u)
        dq = np.hstack([ho.nominal_poses(P0, P1, u, 1), np.repeat(dl(u, 1), 3, axis=1)])
        dq[:, :3] += dphi[:, None] * off(u) + phi[:, None] * off(u, 1)
        for enc, ref in ((box.q, q), (box.dq, dq)):
            tol = 1e-10 * (1 + np.abs(ref))
            assert np.all(enc.lo[i] - tol <= ref) and np.all(ref <= enc.hi[i] + tol), i


# --- path proofs -----------------------------------------------------------------------------


def _dense_margins(path_poses, deltas, offsets, lo, hi, eps_hex, eps_tri, max_offset):
    ev = ROBOT.evaluate(path_poses, deltas)
    legs = ev["legs"]
    return {
        "stroke": float(np.min(np.minimum(legs - lo, hi - legs))),
        "det_hex_ratio": float(np.min(ev["det_hex_ratio"]) - eps_hex),
        "det_tri_ratio": float(np.min(ev["det_tri_ratio"]) - eps_tri),
        "offset": float(max_offset - np.max(np.linalg.norm(offsets, axis=1))),
    }


@pytest.mark.parametrize("delta", [0.25, 0.347])
def test_paper_example_with_a_constant_delta_is_proven_without_bisection(delta):
    proof = prove_path(ROBOT, PathEnclosure(P0, P1, delta), EDGES, max_offset=20.0, **LIMITS)
    assert proof.proven, proof.reason()
    assert proof.bisections == 0 and proof.intervals == 1000
    assert proof.reason() == "" and proof.unproven == ()
    u = np.linspace(0.0, 1.0, 20001)
    dense = _dense_margins(
        ho.nominal_poses(P0, P1, u), delta, np.zeros((len(u), 3)), ROBOT.leg_min,
        ROBOT.leg_max, 0.1, 0.1, 20.0,
    )  # fmt: skip
    for key, lb in proof.min_lower_bound.items():
        assert 0.0 <= lb <= dense[key] + 1e-9, key
        assert dense[key] - lb < 1e-3, key  # and tight
    cert = proof.to_dict()
    assert cert["proven"] and set(cert["min_lower_bound"]) == {
        "stroke",
        "det_hex_ratio",
        "det_tri_ratio",
        "offset",
    }


def test_nominal_ok_problem_is_proven_without_bisection():
    spec = yaml.safe_load((ROOT / "problems/nominal_ok.yaml").read_text())
    path = PathEnclosure(spec["start"], spec["goal"], spec.get("delta", 0.5))
    edges = np.linspace(0.0, 1.0, (spec.get("samples", 101) - 1) * 10 + 1)
    proof = prove_path(ROBOT, path, edges, max_offset=20.0, **LIMITS)
    assert proof.proven and proof.bisections == 0, proof.reason()


def test_paper_example_at_delta_one_half_is_violated_not_just_unproven():
    proof = prove_path(ROBOT, PathEnclosure(P0, P1, 0.5), EDGES, max_offset=20.0, **LIMITS)
    assert not proof.proven and proof.violated
    first = proof.unproven[0]
    assert first.violated and first.measure == "stroke_max"
    assert 0.68 < first.u_lo < 0.70 and first.upper_bound < 0.0
    assert proof.reason().startswith("violated at u = ")
    assert proof.min_lower_bound["stroke"] < -15.0  # docs/model.md: -15.3 mm at u = 1


def test_a_micrometre_dip_between_grid_points_is_not_proven():
    """Leg 1's minimum on the paper path (Delta 0.347) is interior; a lower limit 1 um above
    it makes the path dip below it only between two grid points: every grid point passes (the
    old dense check would certify), the proof must not."""

    def leg1(u):
        return ROBOT.leg_lengths(ho.nominal_poses(P0, P1, [u]), 0.347)[0, 0]

    res = minimize_scalar(leg1, bounds=(0.25, 0.35), method="bounded", options={"xatol": 1e-10})
    u_star, l_star = float(res.x), float(res.fun)
    lo = ROBOT.leg_min.copy()
    lo[0] = l_star + 1e-3
    # a grid of 0.02 with u_star in the middle of a cell
    inner = u_star + 0.02 * (np.arange(-60, 60) + 0.5)
    edges = np.concatenate([[0.0], inner[(inner > 0.0) & (inner < 1.0)], [1.0]])
    grid_legs = ROBOT.leg_lengths(ho.nominal_poses(P0, P1, edges), 0.347)
    assert np.min(grid_legs[:, 0] - lo[0]) > 0.0  # the grid check passes
    limits = dict(LIMITS, lo_legs=lo)
    proof = prove_path(ROBOT, PathEnclosure(P0, P1, 0.347), edges, max_offset=20.0, **limits)
    assert not proof.proven
    assert proof.min_lower_bound["stroke"] <= -1e-3 + 1e-9  # never above the true minimum
    spot = proof.unproven[0]
    assert spot.measure == "stroke_min" and spot.leg == 1
    assert spot.u_lo <= u_star <= spot.u_hi
    if spot.violated:
        assert abs(spot.u_violated - u_star) < 0.01 and spot.upper_bound < 0.0
        assert "violated at u = " in proof.reason()
    assert proof.bisections > 0


def _random_path(rng):
    """A path of one of the planners' forms, with its numpy evaluation."""
    kind = rng.integers(0, 4)
    if kind == 0:  # greedy: linear between samples
        d = np.clip(0.3 + np.cumsum(rng.normal(0, 0.005, 101)), 0.2, 0.45)
        o = np.cumsum(rng.normal(0, 0.2, (101, 3)), axis=0)
        enc = PathEnclosure(P0, P1, PPolyPiece.linear(SAMPLES, d), PPolyPiece.linear(SAMPLES, o))

        def evaluate(u):
            return np.interp(u, SAMPLES, d), np.column_stack(
                [np.interp(u, SAMPLES, o[:, j]) for j in range(3)]
            )

    elif kind == 1:  # greedy, smoothed: clamped cubic splines
        d = np.clip(0.3 + np.cumsum(rng.normal(0, 0.005, (101, 3)), axis=0), 0.2, 0.45)
        o = np.cumsum(rng.normal(0, 0.2, (101, 3)), axis=0)
        cd, co = (
            CubicSpline(SAMPLES, d, bc_type="clamped"),
            CubicSpline(SAMPLES, o, bc_type="clamped"),
        )
        enc = PathEnclosure(P0, P1, PPolyPiece.from_ppoly(cd), PPolyPiece.from_ppoly(co))

        def evaluate(u):
            return cd(u), co(u)

    else:  # optimal: B-spline Delta and bump offset
        c_d = rng.uniform(0.25, 0.45, (8, 1 if kind == 2 else 3))
        c_o = rng.uniform(-10, 10, (10, 3))
        sd, so = (
            BSpline(clamped_uniform_knots(8), c_d, 3),
            BSpline(clamped_uniform_knots(10), c_o, 3),
        )
        enc = PathEnclosure(
            P0,
            P1,
            PPolyPiece.from_control_points(c_d),
            BumpPiece(PPolyPiece.from_control_points(c_o)),
        )

        def evaluate(u):
            return sd(u)[:, 0] if kind == 2 else sd(u), (256 * (u * (1 - u)) ** 4)[:, None] * so(u)

    return enc, evaluate


@settings(max_examples=12, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_a_lower_bound_never_exceeds_the_sampled_minimum(seed):
    rng = np.random.default_rng(seed)
    enc, evaluate = _random_path(rng)
    a = rng.uniform(0.0, 0.98)
    b = min(1.0, a + 10.0 ** rng.uniform(-3, -1.3))
    edges = np.linspace(a, b, int(rng.integers(2, 6)))
    lo = ROBOT.leg_min + rng.uniform(0, 8)
    hi = ROBOT.leg_max - rng.uniform(0, 8)
    eps_hex, eps_tri, max_off = rng.uniform(0, 0.4), rng.uniform(0, 0.4), rng.uniform(5, 20)
    proof = prove_path(
        ROBOT, enc, edges, lo_legs=lo, hi_legs=hi, eps_hex=eps_hex, eps_tri=eps_tri,
        max_offset=max_off, max_depth=4,
    )  # fmt: skip
    u = np.linspace(a, b, 4001)
    deltas, offsets = evaluate(u)
    poses = ho.nominal_poses(P0, P1, u)
    poses[:, :3] += offsets
    dense = _dense_margins(poses, deltas, offsets, lo, hi, eps_hex, eps_tri, max_off)
    for key, lb in proof.min_lower_bound.items():
        assert lb <= dense[key] + 1e-9, (key, lb, dense[key])
    if proof.proven:
        assert all(v >= 0.0 for v in dense.values())
    if min(dense.values()) < -1e-9:
        assert not proof.proven
    for spot in proof.unproven:
        if spot.violated:  # a proven violation is a real one
            q = ho.nominal_poses(P0, P1, [spot.u_violated])
            d, o = evaluate(np.array([spot.u_violated]))
            q[:, :3] += o
            m = _dense_margins(q, d, o, lo, hi, eps_hex, eps_tri, max_off)
            assert min(m.values()) < 1e-9


# --- Delta at an end pose --------------------------------------------------------------------

POSE = np.array([0.0, 0.0, -10.0, 0.0, 0.0, 0.0])


def _narrow_limits(lo_d=0.499, hi_d=0.501):
    """Lower leg limits that leave the pose (z = -10 mm) singularity-free only for Delta in
    [lo_d, hi_d]: the hexapod legs shorten as Delta grows, the tripod legs lengthen."""
    legs_hi = ROBOT.leg_lengths(POSE[None], hi_d)[0]
    legs_lo = ROBOT.leg_lengths(POSE[None], lo_d)[0]
    return np.concatenate([legs_hi[:6], legs_lo[6:]])


def test_a_narrow_delta_window_is_found_never_proven_away():
    lo = _narrow_limits()
    dset = delta_admissible_set(
        ROBOT, POSE, lo_legs=lo, hi_legs=ROBOT.leg_max, eps_hex=0.1, eps_tri=0.1
    )
    assert dset.feasible and not dset.proven_empty
    adm = dset.admissible[:, 0, :]
    assert adm.min() >= 0.499 - 1e-6 and adm.max() <= 0.501 + 1e-6
    assert dset.measure() > 0.0019  # nearly all of the 0.002-wide window
    # nothing inside the window is proven inadmissible
    inad = dset.inadmissible[:, 0, :]
    assert not np.any((inad[:, 0] < 0.5009) & (inad[:, 1] > 0.4991))
    # every proven-admissible Delta is singularity-free in the numpy model
    d = np.linspace(adm.min(), adm.max(), 201)
    legs = ROBOT.leg_lengths(np.repeat(POSE[None], len(d), axis=0), d)
    assert np.all(legs >= lo - 1e-9)
    # below the window the tripod legs are too short, above it the hexapod legs
    for (measure, leg), box in zip(dset.excluded_by, inad, strict=True):
        assert measure == "stroke_min"
        assert (leg >= 7) if box[1] <= 0.5 else (leg <= 6)
    assert dset.nearest(0.2)[0] == pytest.approx(adm.min())
    assert dset.nearest(0.5)[0] == 0.5


def test_a_narrow_window_per_freedom():
    lo = _narrow_limits()
    dset = delta_admissible_set(
        ROBOT, POSE, lo_legs=lo, hi_legs=ROBOT.leg_max, eps_hex=0.1, eps_tri=0.1,
        per_freedom=True,
    )  # fmt: skip
    assert dset.feasible
    adm = dset.admissible
    assert adm[:, 0, 0].min() >= 0.499 - 1e-4 and adm[:, 0, 1].max() <= 0.501 + 1e-4
    # alpha = beta = 0: their Deltas do not matter, and are never cut
    assert np.all(adm[:, 1:, 0] == 0.0) and np.all(adm[:, 1:, 1] == 1.0)
    quick = delta_admissible_set(
        ROBOT, POSE, lo_legs=lo, hi_legs=ROBOT.leg_max, eps_hex=0.1, eps_tri=0.1,
        per_freedom=True, stop_when_feasible=True,
    )  # fmt: skip
    assert quick.feasible and quick.boxes <= dset.boxes


def test_start_out_of_stroke_is_proven_empty():
    dset = delta_admissible_set(
        ROBOT, [0, 0, -40, 0, 0, 0], lo_legs=ROBOT.leg_min, hi_legs=ROBOT.leg_max,
        eps_hex=0.1, eps_tri=0.1,
    )  # fmt: skip
    assert dset.proven_empty and not dset.feasible
    assert "proven" in dset.reason() and "for every scalar Delta in [0, 1]" in dset.reason()
    assert all(m == "stroke_min" for m, _ in dset.excluded_by)


def test_yaw_across_fichters_singularity_flips_the_sign_for_every_delta():
    goal = [0.0, 0.0, 20.0, 0.0, 0.0, 2.0]
    for per_freedom in (False, True):
        sign = prove_ratio_negative(LONG, goal, per_freedom=per_freedom)
        assert sign.negative and sign.sign == -1 and sign.max_upper_bound < 0.0
        assert "< 0" in sign.reason()
        start = prove_ratio_negative(LONG, [0, 0, 0, 0, 0, 0], per_freedom=per_freedom)
        assert not start.negative and start.sign == 1
    dset = delta_admissible_set(
        LONG, goal, lo_legs=LONG.leg_min, hi_legs=LONG.leg_max, eps_hex=0.1, eps_tri=0.1
    )
    assert dset.proven_empty
    assert dset.exclusion_summary() == {"det_hex_ratio below its margin": 1.0}
    # and the sampled model agrees: negative for every Delta
    d = np.linspace(0.0, 1.0, 101)
    assert np.all(LONG.det_hex_ratio(np.repeat([goal], len(d), axis=0), d) < 0.0)


@settings(max_examples=8, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_delta_boxes_agree_with_sampling(seed):
    rng = np.random.default_rng(seed)
    pose = np.concatenate([rng.uniform(-40, 40, 3), rng.uniform(-0.25, 0.25, 3)])
    per_freedom = bool(rng.integers(0, 2))
    dset = delta_admissible_set(
        ROBOT, pose, lo_legs=ROBOT.leg_min, hi_legs=ROBOT.leg_max, eps_hex=0.1, eps_tri=0.1,
        per_freedom=per_freedom, resolution=1e-3 if not per_freedom else 1 / 16,
        max_boxes=3000,
    )  # fmt: skip
    d = 3 if per_freedom else 1

    def sample(boxes, n=20):
        k = rng.integers(0, len(boxes), n)
        t = rng.uniform(0, 1, (n, d))
        pts = boxes[k, :, 0] + t * (boxes[k, :, 1] - boxes[k, :, 0])
        return pts if per_freedom else pts[:, 0]

    def worst_margin(deltas):
        ev = ROBOT.evaluate(np.repeat(pose[None], len(deltas), axis=0), deltas)
        legs = ev["legs"]
        stroke = np.min(np.minimum(legs - ROBOT.leg_min, ROBOT.leg_max - legs), axis=1)
        ratios = np.minimum(ev["det_hex_ratio"], ev["det_tri_ratio"]) - 0.1
        return np.minimum(stroke, ratios)

    # the numpy model's rounding (< 1e-9) is the only slack
    if len(dset.admissible):
        assert np.all(worst_margin(sample(dset.admissible)) >= -1e-9)
    if len(dset.inadmissible):
        assert np.all(worst_margin(sample(dset.inadmissible)) < 1e-9)
    total = np.prod(dset.bounds[:, 1] - dset.bounds[:, 0])
    parts = dset.measure("admissible") + dset.measure("inadmissible") + dset.measure("undecided")
    assert parts == pytest.approx(total, rel=1e-9)
