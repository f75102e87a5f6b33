"""Interval arithmetic (hybrid_opt.kinematics._intervals): outward rounding checked against exact
rational arithmetic, the elementary functions against rigorous bounds, the duals against
analytic derivatives, and the model on interval boxes against the numpy model."""

from __future__ import annotations

import math
from decimal import Decimal, localcontext
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import hybrid_opt as ho
from hybrid_opt.kinematics._elementary import DUAL_OPS, INTERVAL_OPS, cos, sin, sqrt
from hybrid_opt.kinematics._intervals import Dual, Interval
from hybrid_opt.kinematics._model import NUMPY_OPS, inverse_kinematics
from hybrid_opt.kinematics._rounding import down, up

ROBOT = ho.load_robot("problems/robots/default.yaml")

finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
moderate = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)
tiny = st.floats(-1e-300, 1e-300, allow_nan=False, allow_infinity=False, allow_subnormal=True)
unit = st.floats(0.0, 1.0)


def _inside(iv: Interval, exact: Fraction, k: int = 0, overflow: bool = False) -> bool:
    """Whether the exact value is in the interval (an infinite bound is no constraint). With
    ``overflow`` (the exact value may exceed the largest float), a ``nan`` bound (a bound
    that overflowed: "no information", never a claim) is accepted too."""
    lo, hi = float(iv.lo.ravel()[k]), float(iv.hi.ravel()[k])
    if overflow and (math.isnan(lo) or math.isnan(hi)):
        return True
    return (lo == -math.inf or Fraction(lo) <= exact) and (hi == math.inf or exact <= Fraction(hi))


def _make(lo: float, width: float) -> tuple[Interval, float, float]:
    hi = lo + abs(width)
    if not math.isfinite(hi):
        hi = lo
    return Interval(np.array([lo]), np.array([hi])), lo, hi


def _point_in(lo: float, hi: float, t: float) -> float:
    return min(max(lo + t * (hi - lo), lo), hi)


@given(finite)
def test_rounding_steps_at_least_nextafter(x):
    a = np.array([x])
    with np.errstate(over="ignore", invalid="ignore"):
        assert down(a)[0] <= np.nextafter(x, -np.inf)
        assert up(a)[0] >= np.nextafter(x, np.inf)


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # overflows of the extreme cases
@settings(max_examples=300, deadline=None)
@given(
    st.one_of(moderate, tiny),
    st.one_of(moderate, tiny, st.just(0.0)),
    st.one_of(moderate, tiny),
    st.one_of(moderate, tiny, st.just(0.0)),
    unit,
    unit,
)
def test_arithmetic_contains_exact_results(lo1, w1, lo2, w2, t1, t2):
    a, a_lo, a_hi = _make(lo1, w1)
    b, b_lo, b_hi = _make(lo2, w2)
    x, y = _point_in(a_lo, a_hi, t1), _point_in(b_lo, b_hi, t2)
    fx, fy = Fraction(x), Fraction(y)
    assert _inside(a + b, fx + fy)
    assert _inside(a - b, fx - fy)
    assert _inside(a * b, fx * fy)
    assert _inside(-a, -fx)
    assert _inside(a * a, fx * fx)  # a square of one variable
    assert a.square().lo[0] >= 0.0
    # floats and arrays on either side
    assert _inside(a + y, fx + fy) and _inside(y + a, fx + fy)
    assert _inside(a - y, fx - fy) and _inside(y - a, fy - fx)
    assert _inside(a * y, fx * fy) and _inside(y * a, fx * fy)
    assert _inside(np.array([y]) * a, fx * fy) and _inside(np.array([y]) - a, fy - fx)
    if b_lo > 0.0 or b_hi < 0.0:
        big = min(abs(b_lo), abs(b_hi)) < 1e-290  # a quotient may overflow
        assert _inside(a / b, fx / fy, overflow=big)
        assert _inside(x / b, fx / fy, overflow=big)
        assert _inside(1.0 / b, 1 / fy, overflow=big)
    else:  # division by an interval containing 0: the whole line, by choice
        q = a / b
        assert q.lo[0] == -np.inf and q.hi[0] == np.inf
    if y != 0.0:
        assert _inside(a / y, fx / fy, overflow=abs(y) < 1e-290)


@settings(max_examples=200, deadline=None)
@given(st.floats(0.0, 1e12), st.floats(0.0, 1e3), unit)
def test_sqrt_contains_exact_root(lo, width, t):
    a, a_lo, a_hi = _make(lo, width)
    x = Fraction(_point_in(a_lo, a_hi, t))
    r = sqrt(a)
    lo_r, hi_r = Fraction(float(r.lo[0])), Fraction(float(r.hi[0]))
    assert lo_r >= 0
    assert lo_r * lo_r <= x <= hi_r * hi_r  # lo <= sqrt(x) <= hi, exactly


def _sin_cos_bounds(x: float, n: int = 80) -> tuple[tuple[Decimal, Decimal], ...]:
    """Bounds of sin(x) and cos(x) from their Taylor series with remainder, summed in
    60-digit decimal arithmetic (its rounding, < 1e-55, is covered by the 1e-40 slack)."""
    with localcontext() as ctx:
        ctx.prec = 60
        dx = Decimal(x)  # exact
        s = c = Decimal(0)
        term = Decimal(1)  # x^k / k!
        for k in range(n):
            if k % 4 == 0:
                c += term
            elif k % 4 == 1:
                s += term
            elif k % 4 == 2:
                c -= term
            else:
                s -= term
            term = term * dx / (k + 1)
        rem = abs(term) + Decimal("1e-40")  # |x|^n / n! bounds both remainders
        one = Decimal(1)
        return (max(s - rem, -one), min(s + rem, one)), (max(c - rem, -one), min(c + rem, one))


@settings(max_examples=150, deadline=None)
@given(st.floats(-7.0, 7.0), st.floats(0.0, 8.0), unit)
def test_sin_cos_contain_true_values(lo, width, t):
    a, a_lo, a_hi = _make(lo, width)
    x = _point_in(a_lo, a_hi, t)
    (s_lo, s_hi), (c_lo, c_hi) = _sin_cos_bounds(x)
    s, c = sin(a), cos(a)
    assert Decimal(float(s.lo[0])) <= s_lo and s_hi <= Decimal(float(s.hi[0]))
    assert Decimal(float(c.lo[0])) <= c_lo and c_hi <= Decimal(float(c.hi[0]))
    assert -1.0 <= s.lo[0] <= s.hi[0] <= 1.0


def test_sin_cos_extrema_inside_an_interval():
    a = Interval(np.array([1.0, -2.0, 3.0, 0.1, -0.1]), np.array([2.0, -1.0, 3.2, 0.2, 0.1]))
    s, c = sin(a), cos(a)
    assert s.hi[0] == 1.0  # pi/2 inside [1, 2]
    assert s.lo[1] == -1.0  # -pi/2 inside [-2, -1]
    assert c.lo[2] == -1.0  # pi inside [3, 3.2]
    assert c.hi[4] == 1.0  # 0 inside [-0.1, 0.1]
    # no extremum inside: the ends decide, tightly
    assert s.hi[3] == pytest.approx(math.sin(0.2), abs=1e-14)
    assert s.lo[3] == pytest.approx(math.sin(0.1), abs=1e-14)
    # a huge or infinite argument: the whole range
    w = sin(Interval(np.array([0.0, -np.inf]), np.array([10.0, 1.0])))
    assert np.all(w.lo == -1.0) and np.all(w.hi == 1.0)


def test_broadcasting_legs_against_batches():
    legs = INTERVAL_OPS.column(np.array([1.0, 2.0, 3.0]))  # (3, 1): constant over 3 legs
    batch = Interval(np.linspace(0.0, 1.0, 5), np.linspace(0.0, 1.0, 5) + 0.5)  # (5,)
    prod = legs * batch
    assert prod.shape == (3, 5)
    assert np.all(prod.lo <= legs.lo * batch.lo) and np.all(prod.hi >= legs.hi * batch.hi)
    assert prod[1].shape == (5,)
    with pytest.raises(TypeError):
        bool(batch)
    with pytest.raises(ValueError):
        Interval(1.0, 0.0)


@settings(max_examples=100, deadline=None)
@given(st.floats(0.1, 2.0), st.floats(0.0, 0.05), unit)
def test_dual_contains_value_and_derivative(lo, width, t):
    """f(u) = sqrt(u^2 + 1) * sin(u) / (2 + cos(3 u)) - 1 / u on a box of u."""
    u_box = Interval(np.array([lo]), np.array([lo + width]))
    x = Dual.variable(u_box, Interval.point(np.ones(1)))
    f = sqrt(x * x + 1.0) * sin(x) / (2.0 + cos(3.0 * x)) - 1.0 / x
    v = _point_in(lo, lo + width, t)
    g = math.sqrt(v * v + 1.0)
    num, den = g * math.sin(v), 2.0 + math.cos(3.0 * v)
    val = num / den - 1.0 / v
    dnum = v / g * math.sin(v) + g * math.cos(v)
    dden = -3.0 * math.sin(3.0 * v)
    der = (dnum * den - num * dden) / den**2 + 1.0 / v**2
    tol = 1e-12 * (1.0 + abs(val) + abs(der))
    assert f.val.lo[0] - tol <= val <= f.val.hi[0] + tol
    assert f.der.lo[0, 0] - tol <= der <= f.der.hi[0, 0] + tol


def _box(rng, n, centre, half):
    lo = centre - half
    hi = centre + half
    return [Interval(np.full(n, lo[k]), np.full(n, hi[k])) for k in range(len(centre))]


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_model_on_a_box_contains_the_numpy_model(seed):
    rng = np.random.default_rng(seed)
    centre = np.concatenate([rng.uniform(-30, 30, 3), rng.uniform(-0.2, 0.2, 3)])
    half = np.concatenate([rng.uniform(0, 0.5, 3), rng.uniform(0, 5e-3, 3)])
    d_c, d_h = rng.uniform(0.1, 0.9, 3), rng.uniform(0, 0.01, 3)
    pose = _box(rng, 1, centre, half)
    delta = _box(rng, 1, d_c, d_h)
    kin = inverse_kinematics(INTERVAL_OPS, ROBOT.geometry, tuple(pose), tuple(delta))
    legs = [kin.hex_legs, kin.tri_legs]
    dh, dt = kin.det_hex(), kin.det_tri()
    pts = centre + half * rng.uniform(-1, 1, (200, 6))
    dls = d_c + d_h * rng.uniform(-1, 1, (200, 3))
    ref = inverse_kinematics(NUMPY_OPS, ROBOT.geometry, tuple(pts.T), tuple(dls.T))
    for iv, num in zip(legs, [ref.hex_legs, ref.tri_legs], strict=True):
        assert np.all(iv.lo <= num + 1e-9) and np.all(num <= iv.hi + 1e-9)
    for iv, num in ((dh, ref.det_hex()), (dt, ref.det_tri())):
        tol = 1e-9 * np.max(np.abs(num))
        assert np.all(iv.lo <= num + tol) and np.all(num <= iv.hi + tol)


def test_model_at_a_point_is_tight_and_matches_the_robot():
    poses = np.array([[10.0, 10.0, 10.0, 0.0, 0.0, 0.0], [-20.0, 15.0, 30.0, 0.1, -0.15, 0.2]])
    delta = np.array([0.25, 0.5])
    pose = tuple(Interval.point(poses[:, k]) for k in range(6))
    d = Interval.point(delta)
    kin = inverse_kinematics(INTERVAL_OPS, ROBOT.geometry, pose, (d, d, d))
    ev = ROBOT.evaluate(poses, delta)
    legs = np.concatenate([kin.hex_legs.lo, kin.tri_legs.lo]).T
    np.testing.assert_allclose(legs, ev["legs"], rtol=0, atol=1e-10)
    rh = kin.det_hex() / ROBOT.det_hex_home
    assert np.all(rh.hi - rh.lo < 1e-9)
    assert np.all(rh.lo - 1e-12 <= ev["det_hex_ratio"]) and np.all(
        ev["det_hex_ratio"] <= rh.hi + 1e-12
    )


def test_dual_model_derivative_matches_finite_differences():
    """Derivatives along a direction of (pose, delta) from DUAL_OPS at a point contain the
    central difference of the numpy model (to its truncation error)."""
    rng = np.random.default_rng(3)
    q0 = np.array([12.0, -8.0, 25.0, 0.08, -0.12, 0.3, 0.3, 0.4, 0.6])
    dq = rng.normal(size=9) * np.array([10, 10, 10, 0.1, 0.1, 0.1, 0.2, 0.2, 0.2])
    comps = [
        Dual.variable(Interval.point(q0[k : k + 1]), Interval.point(dq[k : k + 1]))
        for k in range(9)
    ]
    kin = inverse_kinematics(DUAL_OPS, ROBOT.geometry, tuple(comps[:6]), tuple(comps[6:]))
    h = 1e-6

    def num(q):
        k = inverse_kinematics(NUMPY_OPS, ROBOT.geometry, tuple(q[:6, None]), tuple(q[6:, None]))
        return np.concatenate([k.hex_legs[:, 0], k.tri_legs[:, 0], k.det_hex(), k.det_tri()])

    fd = (num(q0 + h * dq) - num(q0 - h * dq)) / (2 * h)
    lo = np.concatenate(
        [
            kin.hex_legs.der.lo[:, 0, 0],
            kin.tri_legs.der.lo[:, 0, 0],
            kin.det_hex().der.lo[:, 0],
            kin.det_tri().der.lo[:, 0],
        ]
    )
    hi = np.concatenate(
        [
            kin.hex_legs.der.hi[:, 0, 0],
            kin.tri_legs.der.hi[:, 0, 0],
            kin.det_hex().der.hi[:, 0],
            kin.det_tri().der.hi[:, 0],
        ]
    )
    tol = 1e-5 * (1 + np.abs(fd))
    assert np.all(lo - tol <= fd) and np.all(fd <= hi + tol)
    assert np.all(hi - lo <= 1e-6 * (1 + np.abs(fd)))  # a point: the derivative is tight


def test_laplace_determinant_survives_a_zero_pivot():
    """H of a pose on Fichter's singularity (gamma = pi/2): the enclosure of det H contains 0
    and stays narrow (an LU-based interval determinant would blow up)."""
    pose = tuple(Interval.point(np.array([v])) for v in (0.0, 0.0, 0.0, 0.0, 0.0, np.pi / 2))
    d = Interval.point(np.array([0.5]))
    kin = inverse_kinematics(INTERVAL_OPS, ROBOT.geometry, pose, (d, d, d))
    r = kin.det_hex() / ROBOT.det_hex_home
    assert r.lo[0] <= 0.0 <= r.hi[0]
    assert r.hi[0] - r.lo[0] < 1e-9


# --- infinite bounds and nan: the whole line, never a warning -------------------------------

INF = math.inf
#: intervals with 0 inside, at an end, and infinite ends
WILD = [
    (0.0, 0.0),
    (0.0, 1.0),
    (-1.0, 0.0),
    (-2.0, 3.0),
    (0.0, INF),
    (-INF, 0.0),
    (1.0, INF),
    (-INF, -1.0),
    (-INF, INF),
    (1e308, 1.7e308),
]


def _quiet(fn):
    """``fn()`` with every warning an error (as under ``python -W error``)."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        return fn()


def _no_nan(iv: Interval) -> bool:
    return not (np.isnan(iv.lo).any() or np.isnan(iv.hi).any())


@pytest.mark.parametrize("a", WILD)
@pytest.mark.parametrize("b", WILD)
def test_wild_intervals_give_no_nan_and_no_warning(a, b):
    x, y = (
        Interval(np.array([a[0]]), np.array([a[1]])),
        Interval(np.array([b[0]]), np.array([b[1]])),
    )
    ops = (
        lambda: (x + y, x - y, y - x, x * y, x / y, x.reciprocal(), x.square(), x * 0.0),
        lambda: (x * INF, x + INF, 2.0 - x, x / 1e-300, sqrt(x), sin(x), cos(x)),
        lambda: (x * np.array([0.0]),),
    )
    results = [r for op in ops for r in _quiet(op)]
    for r in results:
        assert _no_nan(r) and np.all(r.lo <= r.hi)
    assert not np.isnan(_quiet(x.mid)).any()


def test_products_sums_and_quotients_of_infinite_ends():
    def iv(lo, hi):
        return Interval(np.array([lo]), np.array([hi]))

    def bounds(r):
        return float(r.lo[0]), float(r.hi[0])

    with np.errstate(all="raise"):  # a flag the arithmetic does not silence would raise here
        # 0 * inf at a corner: no information, the whole line (never nan)
        assert bounds(iv(0.0, 1.0) * iv(1.0, INF)) == (-INF, INF)
        assert bounds(iv(0.0, 0.0) * iv(-INF, INF)) == (-INF, INF)
        # no 0 * inf: the bounds are the extended-real ones
        assert bounds(iv(1.0, 2.0) * iv(1.0, INF))[1] == INF
        assert 0.0 < bounds(iv(1.0, 2.0) * iv(1.0, INF))[0] <= 1.0
        # inf - inf
        assert bounds(iv(-INF, 1.0) + iv(2.0, INF)) == (-INF, INF)
        assert bounds(iv(1.0, INF) - iv(1.0, INF)) == (-INF, INF)
        # a lower bound that overflows to +inf rounds down to nan: the whole line
        assert bounds(iv(1e308, 1e308) + iv(1e308, 1e308)) == (-INF, INF)
        assert bounds(iv(1e308, 1e308).square()) == (0.0, INF)
        # 1 / x across 0, and at 0
        assert bounds(iv(-1.0, 2.0).reciprocal()) == (-INF, INF)
        assert bounds(iv(0.0, 0.0).reciprocal()) == (-INF, INF)
        assert bounds(iv(2.0, INF).reciprocal()) == (0.0 - 2.0**-1074, pytest.approx(0.5))
        assert bounds(iv(1.0, 2.0) / iv(-INF, INF)) == (-INF, INF)


def test_a_dual_reciprocal_across_a_pole_bounds_nothing():
    # x(u) = u - 0.5 on [0, 1]: x' = 1, and 1/x jumps from -inf to inf; no derivative bound
    # (here, -1/x^2 <= 0 everywhere it exists) may be used across the pole
    x = Dual.variable(Interval(np.array([-0.5, 0.5]), np.array([0.5, 1.5])), Interval(np.ones(2)))
    r = _quiet(x.reciprocal)
    assert r.der.lo[0, 0] == -INF and r.der.hi[0, 0] == INF
    assert r.der.hi[1, 0] < 0.0  # away from the pole: -1/x^2 in [-4, -1/2.25]
    z = Dual.variable(Interval(np.array([-1.0]), np.array([1.0])), Interval(np.zeros(1)))
    rz = _quiet(z.reciprocal)  # a zero derivative times 1/x^2 = [0, inf]: still the whole line
    assert rz.der.lo[0, 0] == -INF and rz.der.hi[0, 0] == INF


wide = st.one_of(
    st.floats(-1e6, 1e6), st.just(0.0), st.just(INF), st.just(-INF), st.floats(-1e-300, 1e-300)
)


@settings(max_examples=300, deadline=None)
@given(wide, wide, wide, wide, unit, unit)
def test_a_point_inside_the_inputs_maps_inside_the_output(a1, a2, b1, b2, t1, t2):
    (alo, ahi), (blo, bhi) = sorted((a1, a2)), sorted((b1, b2))
    a = Interval(np.array([alo]), np.array([ahi]))
    b = Interval(np.array([blo]), np.array([bhi]))

    def finite_point(lo, hi, t):  # a real number inside [lo, hi] (an infinite end is a limit)
        lo_f = max(lo, -1e12)
        hi_f = min(hi, 1e12)
        if lo_f > hi_f:  # [inf, inf] or [-inf, -inf] hold no real number
            return None
        return _point_in(lo_f, hi_f, t)

    x, y = finite_point(alo, ahi, t1), finite_point(blo, bhi, t2)
    if x is None or y is None:
        return
    fx, fy = Fraction(x), Fraction(y)
    out = _quiet(lambda: (a + b, a - b, a * b, a.square(), a / b, b.reciprocal()))
    for r in out:
        assert _no_nan(r)
    assert _inside(out[0], fx + fy) and _inside(out[1], fx - fy) and _inside(out[2], fx * fy)
    assert _inside(out[3], fx * fx)
    if y != 0.0:
        assert _inside(out[4], fx / fy) and _inside(out[5], 1 / fy)
