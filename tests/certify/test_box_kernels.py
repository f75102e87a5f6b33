"""The batched Delta proofs' plain enclosures compiled: the symbolic intervals write numpy's
interval arithmetic as an SX program, whose compiled forms (SIMD and scalar) give numpy's
bounds bit for bit; the emitter's comparison, choice and rounding operations are the virtual
machine's bit for bit on nan, infinities and signed zeros; the proofs decide alike with and
without the kernels; a product's ``0 * inf`` corner, where the kernel is tighter than numpy,
is sound."""

from __future__ import annotations

import shutil
import subprocess

import casadi as ca
import numpy as np
import pytest

from hybrid_opt._runtime import kernel_cache
from hybrid_opt._runtime.batch_c import batch_source, dense_sizes, entry_name
from hybrid_opt._runtime.batch_kernel import load_batch
from hybrid_opt.certify import _box_kernels
from hybrid_opt.certify._box_kernels import box_function
from hybrid_opt.certify._plain_enclosures import leg_enclosure, plain_kinematics
from hybrid_opt.certify._pose_batch import delta_sets_batch
from hybrid_opt.kinematics import Interval, SymInterval, literal
from hybrid_opt.kinematics._intervals import _MAX

needs_cc = pytest.mark.skipif(shutil.which("gcc") is None, reason="no gcc")

_SCALAR_FLAGS = ("-O1", "-ffp-contract=off", "-shared", "-fPIC")


def _scalar_form(fn: ca.Function, folder):
    """``fn``'s scalar batch form (the quick compiler's), compiled by gcc."""
    src = folder / f"{fn.name()}.c"
    src.write_text(batch_source(fn, entry_name(fn), vector=False))
    lib = folder / f"{fn.name()}.so"
    subprocess.run(["gcc", *_SCALAR_FLAGS, str(src), "-o", str(lib), "-lm"], check=True)
    return load_batch(lib, fn, quick=True)


def _vector_form(fn: ca.Function, folder):
    src = folder / f"{fn.name()}_v.c"
    src.write_text(batch_source(fn, entry_name(fn), vector=True))
    lib = folder / f"{fn.name()}_v.so"
    flags = ("-O2", "-ffp-contract=off", "-shared", "-fPIC")
    subprocess.run(["gcc", *flags, str(src), "-o", str(lib), "-lm"], check=True)
    return load_batch(lib, fn)


_SPECIAL = [np.nan, np.inf, -np.inf, 0.0, -0.0, 1.0, -1.0, 2.5, -2.5, 1e-300, 5e-324, _MAX]


@needs_cc
@pytest.mark.parametrize("form", ["vector", "scalar"])
def test_comparisons_choices_and_rounding_are_the_virtual_machines(tmp_path, form):
    """fmin, fmax (C's: a nan operand gives the other; on a tie of -0.0 and 0.0 the first, as
    the virtual machine), fabs, floor, ceil, <, <=, and, or, not and if-else on every pair
    of special values, bit for bit, including 9 pairs (not a multiple of the four lanes: the
    padded tail)."""
    with literal():
        x, y = ca.SX.sym("x"), ca.SX.sym("y")
        outs = [
            ca.fmin(x, y),
            ca.fmax(x, y),
            ca.fabs(x),
            ca.floor(x),
            ca.ceil(y),
            x < y,
            x <= y,
            ca.logic_and(x, y),
            ca.logic_or(x, y),
            ca.logic_not(x),
            ca.if_else(x < y, x * 3.0, y - 1.0),
        ]
        fn = ca.Function("ops", [x, y], [ca.vertcat(*outs)])
    build = _vector_form if form == "vector" else _scalar_form
    kernel = build(fn, tmp_path)
    a, b = np.meshgrid(_SPECIAL, _SPECIAL)
    xs, ys = a.ravel()[:, None], b.ravel()[:, None]
    for n in (len(xs), 9):
        (got,) = kernel(xs[:n], ys[:n])
        want = np.asarray(fn.map(n)(xs[:n].T, ys[:n].T)).T
        assert np.array_equal(got.view(np.int64), want.view(np.int64))  # zeros' signs too


def test_a_bound_that_overflows_becomes_infinite_in_the_program():
    """[MAX, MAX] + [MAX, MAX]: the lower sum overflows, its downward step gives nan, which
    the program must make -inf as numpy does. CasADi would drop ``fmax(x, -inf)`` as it
    builds: :func:`literal` keeps it (and restores CasADi's setting after)."""
    before = ca.GlobalOptions.getSimplificationOnTheFly()
    with literal():
        x = ca.SX.sym("x")
        s = SymInterval.point(x) + SymInterval.point(x)
        fn = ca.Function("add", [x], [s.lo, s.hi])
    assert ca.GlobalOptions.getSimplificationOnTheFly() == before
    ref = Interval.point(np.array([_MAX])) + Interval.point(np.array([_MAX]))
    lo, hi = (float(v) for v in fn(_MAX))
    assert (lo, hi) == (ref.lo[0], ref.hi[0]) == (-np.inf, np.inf)


def _boxes(n: int, d: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Poses (mm, rad) and Delta boxes: wide, narrow and point boxes, some beyond [0, 1]."""
    rng = np.random.default_rng(seed)
    poses = rng.uniform(-1, 1, (n, 6)) * [150, 150, 150, 0.35, 0.35, 0.5]
    a, b = rng.uniform(-0.2, 1.2, (n, d)), rng.uniform(-0.2, 1.2, (n, d))
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    narrow = rng.random(n) < 0.3
    hi[narrow] = lo[narrow] + 1e-9
    lo[: n // 10] = hi[: n // 10]
    return poses, lo, hi


def _numpy(robot, kind, poses, lo, hi) -> list[Interval]:
    pts = tuple(Interval.point(poses[:, k].copy()) for k in range(6))
    if lo.shape[1] == 1:
        x = Interval(lo[:, 0].copy(), hi[:, 0].copy())
        delta = (x, x, x)
    else:
        delta = tuple(Interval(lo[:, j].copy(), hi[:, j].copy()) for j in range(3))
    if kind == "legs":
        return [leg_enclosure(robot.geometry, pts, delta)]
    return list(plain_kinematics(robot.geometry, pts, delta))


def _kernel_intervals(kind, outs) -> list[tuple[np.ndarray, np.ndarray]]:
    if kind == "legs":
        return [(outs[0].T, outs[1].T)]
    return [(outs[0].T, outs[1].T), (outs[2][:, 0], outs[2][:, 1]), (outs[3][:, 0], outs[3][:, 1])]


@needs_cc
@pytest.mark.parametrize("kind", ["legs", "plain"])
@pytest.mark.parametrize("d", [1, 3])
def test_the_compiled_enclosures_are_numpys_bit_for_bit(robot, kind, d):
    """The optimised library (the session's cache) on 1,001 boxes; each enclosure also holds
    the model's point values at Deltas sampled in its box."""
    kernel = kernel_cache.batched(box_function(robot, kind, d), now=True)
    assert kernel is not None and not kernel.quick
    poses, lo, hi = _boxes(1001, d, seed=d)
    got = _kernel_intervals(kind, kernel(poses, lo, hi))
    for ref, (g_lo, g_hi) in zip(_numpy(robot, kind, poses, lo, hi), got, strict=True):
        assert np.array_equal(ref.lo, g_lo) and np.array_equal(ref.hi, g_hi)
    rng = np.random.default_rng(5)
    for _ in range(3):
        t = rng.random(lo.shape)
        delta = np.broadcast_to(lo + t * (hi - lo), (len(lo), 3))
        ev = robot.evaluate(poses, delta, any_delta=True)
        legs_lo, legs_hi = got[0]
        assert np.all(legs_lo.T <= ev["legs"]) and np.all(ev["legs"] <= legs_hi.T)
        if kind == "plain":
            for (b_lo, b_hi), key, home in (
                (got[1], "det_hex_ratio", robot.det_hex_home),
                (got[2], "det_tri_ratio", robot.det_tri_home),
            ):
                value = ev[key] * home  # rounded: within 1e-12 of the exact one
                slack = 1e-12 * np.abs(value) + 1e-9
                assert np.all(b_lo <= value + slack) and np.all(value - slack <= b_hi)


@needs_cc
def test_the_scalar_form_is_numpys_too(robot, tmp_path):
    """The quick compiler's form (plain doubles, no vector extensions) of the largest
    program, per freedom."""
    fn = box_function(robot, "plain", 3)
    kernel = _scalar_form(fn, tmp_path)
    poses, lo, hi = _boxes(203, 3, seed=9)
    got = _kernel_intervals("plain", kernel(poses, lo, hi))
    for ref, (g_lo, g_hi) in zip(_numpy(robot, "plain", poses, lo, hi), got, strict=True):
        assert np.array_equal(ref.lo, g_lo) and np.array_equal(ref.hi, g_hi)
    assert dense_sizes(fn) == ([6, 3, 3], [9, 9, 2, 2])


@needs_cc
@pytest.mark.parametrize("per_freedom", [False, True])
def test_the_proofs_decide_alike_with_and_without_the_kernels(robot, monkeypatch, per_freedom):
    """The same admissible and undecided boxes, box for box, with the kernels (counted) and
    in numpy (``HYBRID_OPT_COMPILE=0``), on poses near and beyond the stroke limits."""
    rng = np.random.default_rng(3)
    poses = rng.uniform(-1, 1, (700, 6)) * [140, 140, 60, 0.3, 0.3, 0.3]
    poses[:, 2] += 60.0
    kw = dict(
        lo_legs=robot.leg_min,
        hi_legs=robot.leg_max,
        eps_hex=0.1,
        eps_tri=0.1,
        per_freedom=per_freedom,
        max_boxes=256,
    )
    calls = []
    real = _box_kernels._kernel

    def counted(*args):
        k = real(*args)
        calls.append(k is not None)
        return k

    monkeypatch.setattr(_box_kernels, "_kernel", counted)
    monkeypatch.setattr(kernel_cache, "_LATER", {})
    compiled = delta_sets_batch(robot, poses, **kw)
    assert any(calls)  # the first tests of a few boxes may run in numpy
    monkeypatch.setenv("HYBRID_OPT_COMPILE", "0")
    monkeypatch.setattr(kernel_cache, "_LATER", {})
    calls.clear()
    plain = delta_sets_batch(robot, poses, **kw)
    assert calls and not any(calls)
    assert compiled.feasible.any() and compiled.infeasible.any()
    for name in ("admissible", "admissible_pose", "undecided", "undecided_pose", "boxes"):
        assert np.array_equal(getattr(compiled, name), getattr(plain, name)), name


def test_small_tests_stay_in_numpy_until_the_kernel_is_at_hand(robot, monkeypatch):
    """A first test of fewer than BOX_KERNEL_MIN boxes does not build the program (nor
    look the kernel up)."""
    monkeypatch.setattr(kernel_cache, "_LATER", {})
    built = []
    monkeypatch.setattr(_box_kernels, "box_function", lambda *a: built.append(a))
    poses, lo, hi = _boxes(_box_kernels.BOX_KERNEL_MIN - 1, 1, seed=1)
    assert _box_kernels.leg_bounds(robot, poses, lo, hi) is None
    assert not built


@needs_cc
def test_a_zero_times_an_unbounded_factor_is_tighter_than_numpy_and_sound(robot):
    """z = 0 with Delta in [0, inf]: the tripod's share (1 - Delta) z is 0 for every real
    Delta, which the kernel's product finds (fmin/fmax leave the nan corner 0 * inf out)
    where numpy's gives the whole line; the legs it bounds hold the model's legs at Deltas
    sampled up to 1e12."""
    kernel = kernel_cache.batched(box_function(robot, "legs", 1), now=True)
    poses = np.array([[10.0, -20.0, 0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.05, -0.03, 0.1]])
    lo, hi = np.zeros((2, 1)), np.full((2, 1), np.inf)
    legs_lo, legs_hi = kernel(poses, lo, hi)
    (ref,) = _numpy(robot, "legs", poses, lo, hi)
    assert np.all(np.isfinite(legs_hi[0])) and not np.all(np.isfinite(ref.hi[:, 0]))
    for delta in (0.0, 0.5, 1.0, 3.0, 1e3, 1e6, 1e12):
        legs = robot.evaluate(poses, np.full((2, 3), delta), any_delta=True)["legs"]
        finite = np.isfinite(legs)
        assert np.all((legs_lo <= legs)[finite]) and np.all((legs <= legs_hi)[finite])


def test_the_programs_are_kept_under_the_sources_read_at_import(robot, monkeypatch, tmp_path):
    """The programs' file is keyed on the sources as this process imported them (read once,
    at import: a source edited later is not taken for the code that runs); without readable
    sources the program is built and not kept."""
    monkeypatch.setenv("HYBRID_OPT_CACHE", str(tmp_path))
    monkeypatch.setattr(_box_kernels, "_FUNCTIONS", {})
    monkeypatch.setattr(_box_kernels, "_sources", lambda: pytest.fail("sources read again"))
    assert _box_kernels._SOURCES and len(_box_kernels._SOURCES) == 64
    fn = box_function(robot, "legs", 1)
    (kept,) = tmp_path.glob("legs_box1-*.casadi")
    assert kept.read_text().partition("\n")[2] == fn.serialize()
    monkeypatch.setattr(_box_kernels, "_FUNCTIONS", {})
    monkeypatch.setattr(_box_kernels, "_SOURCES", None)
    again = box_function(robot, "legs", 3)
    assert again.name() == "legs_box3" and not list(tmp_path.glob("legs_box3-*"))
