"""The compiled kinematics kernel against the numpy path, its cache, and the fallbacks."""

from __future__ import annotations

import os
import shutil

import casadi as ca
import numpy as np
import pytest

from hybrid_opt._runtime import kernel_cache
from hybrid_opt._runtime.batch_c import LANES, UnsupportedOperation, batch_source
from hybrid_opt.errors import InputError
from hybrid_opt.kinematics import _compiled, legs_and_ratios

needs_cc = pytest.mark.skipif(
    shutil.which("gcc") is None and shutil.which("cc") is None, reason="no C compiler"
)


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """A fresh kernel cache folder, and this process's kernels forgotten."""
    monkeypatch.setenv("HYBRID_OPT_CACHE", str(tmp_path))
    monkeypatch.delenv("HYBRID_OPT_COMPILE", raising=False)
    monkeypatch.delenv("CC", raising=False)
    monkeypatch.setenv("HYBRID_OPT_QUICK_CC", "0")  # the background's own behaviour
    _forget(monkeypatch)
    monkeypatch.setattr(kernel_cache, "_NOTICE", {"given": False})
    return tmp_path


def _forget(monkeypatch) -> None:
    """This process's kernels and failed compiles forgotten: a new process."""
    monkeypatch.setattr(_compiled, "_KERNELS", {})
    monkeypatch.setattr(kernel_cache, "_LOADED", {})
    monkeypatch.setattr(kernel_cache, "_FAILED", set())


def _poses(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    poses = rng.uniform(-1, 1, (n, 6)) * np.array([40, 40, 40, 0.3, 0.3, 0.4])
    return poses, rng.uniform(0, 1, (n, 3))


def _near_singular(n: int) -> np.ndarray:
    """Poses within 1e-13 .. 1e-3 rad of the Fichter singularity (gamma = +-pi/2, no tilt)."""
    rng = np.random.default_rng(5)
    poses = np.zeros((n, 6))
    poses[:, :3] = rng.uniform(-30, 30, (n, 3))
    sign = np.where(rng.uniform(size=n) < 0.5, -1.0, 1.0)
    poses[:, 5] = sign * np.pi / 2 + rng.choice([-1.0, 1.0], n) * 10.0 ** rng.uniform(-13, -3, n)
    return poses


def _assert_agree(fast: dict, ref: dict) -> None:
    """Legs to 1e-12 relative; the ratios to 1e-12 of their home value 1."""
    assert set(fast) == set(ref) == {"legs", "det_hex_ratio", "det_tri_ratio"}
    np.testing.assert_allclose(fast["legs"], ref["legs"], rtol=1e-12, atol=0)
    for key in ("det_hex_ratio", "det_tri_ratio"):
        np.testing.assert_allclose(fast[key], ref[key], rtol=1e-12, atol=1e-12)


@needs_cc
def test_compiled_agrees_with_numpy_on_random_and_near_singular_poses(robot, cache):
    poses, deltas = _poses(30_000)
    poses = np.vstack([poses, _near_singular(2_000)])
    deltas = np.vstack([deltas, np.full((2_000, 3), 0.5)])
    fast = legs_and_ratios(robot, poses, deltas)
    kernel = _compiled.kernel_for(robot)
    assert kernel is not None
    direct = kernel(poses, deltas)
    for key in direct:  # the kernel's numbers: it was used (compiled for this batch)
        assert np.array_equal(fast[key], direct[key])
    ref = robot.evaluate(poses, deltas)
    _assert_agree(fast, ref)
    # the legs are the same operations on the same numbers: bitwise equal
    assert np.array_equal(fast["legs"], ref["legs"])
    near = slice(30_000, None)
    assert np.max(np.abs(ref["det_hex_ratio"][near])) < 1e-2  # they are near the singularity
    assert np.all(np.sign(fast["det_hex_ratio"][near]) == np.sign(ref["det_hex_ratio"][near]))


@needs_cc
@pytest.mark.parametrize("n", [0, 1, LANES - 1, LANES, LANES + 1, 4 * LANES + 3])
def test_batch_tails_and_delta_shapes(robot, cache, n):
    """Batches not a multiple of the kernel's step, and each accepted form of delta."""
    poses, deltas = _poses(n, seed=n)
    for delta in (0.3, deltas[:, 0], deltas, np.array([[0.1, 0.6, 0.9]])):
        fast = legs_and_ratios(robot, poses, delta, compiled=True)
        assert fast["legs"].shape == (n, 9)
        _assert_agree(fast, robot.evaluate(poses, delta))


@needs_cc
def test_input_errors_are_the_numpy_paths(robot, cache):
    poses, _ = _poses(10)
    with pytest.raises(InputError, match=r"delta must lie in \[0, 1\]"):
        legs_and_ratios(robot, poses, 1.5, compiled=True)
    with pytest.raises(InputError, match="poses must be finite"):
        legs_and_ratios(robot, np.full((3, 6), np.nan), 0.5, compiled=True)
    out = legs_and_ratios(robot, poses, 1.5, any_delta=True, compiled=True)
    _assert_agree(out, robot.evaluate(poses, 1.5, any_delta=True))


@needs_cc
def test_cache_reused_and_a_damaged_library_rebuilt(robot, cache, monkeypatch):
    first = _compiled.kernel_for(robot)
    assert first is not None and first.compile_s > 0
    assert first.library.parent == cache
    _forget(monkeypatch)  # a new process, the same folder
    again = _compiled.kernel_for(robot)
    assert again is not None and again.compile_s == 0.0 and again.library == first.library
    damaged = cache / "damaged"  # a new file renamed over it: the loaded one stays mapped
    damaged.write_bytes(first.library.read_bytes()[:1000])
    damaged.replace(first.library)  # its digest is not the recorded one
    _forget(monkeypatch)
    rebuilt = _compiled.kernel_for(robot)
    assert rebuilt is not None and rebuilt.compile_s > 0
    poses, deltas = _poses(100)
    _assert_agree(rebuilt(poses, deltas), robot.evaluate(poses, deltas))


def _numpy_used(robot) -> None:
    poses, deltas = _poses(_compiled.COMPILED_MIN)
    out = legs_and_ratios(robot, poses, deltas)
    ref = robot.evaluate(poses, deltas)
    for key in ref:  # the numpy path itself: bitwise equal
        assert np.array_equal(out[key], ref[key])


def test_fallback_when_compiling_is_off(robot, cache, monkeypatch):
    monkeypatch.setenv("HYBRID_OPT_COMPILE", "0")
    assert _compiled.kernel_for(robot) is None
    _numpy_used(robot)


def test_fallback_without_a_compiler(robot, cache, monkeypatch):
    monkeypatch.setattr(kernel_cache, "_compiler", lambda: None)
    assert _compiled.kernel_for(robot) is None
    _numpy_used(robot)


@needs_cc
def test_fallback_when_the_compile_fails(robot, cache, monkeypatch, caplog):
    false = shutil.which("false")
    if false is None:
        pytest.skip("no false(1)")
    monkeypatch.setattr(kernel_cache, "_compiler", lambda: false)
    with caplog.at_level("WARNING"):
        assert _compiled.kernel_for(robot) is None
        assert _compiled.kernel_for(robot) is None  # not tried again in this process
    notices = [r for r in caplog.records if "compiling kinematics_batch" in r.getMessage()]
    assert len(notices) == 1
    assert not list(cache.glob("*.so"))  # nothing half-written left
    _numpy_used(robot)


@needs_cc
def test_fallback_with_a_read_only_cache_folder(robot, cache, monkeypatch):
    folder = cache / "ro"
    folder.mkdir()
    folder.chmod(0o500)
    try:
        monkeypatch.setenv("HYBRID_OPT_CACHE", str(folder))
        probe = folder / "probe"
        try:
            probe.write_text("")  # root writes anyway: nothing to test
            probe.unlink()
            pytest.skip("the folder stays writable (running as root)")
        except OSError:
            pass
        assert _compiled.kernel_for(robot) is None
        _numpy_used(robot)
    finally:
        folder.chmod(0o700)


@needs_cc
def test_small_batches_use_the_kernel_only_when_the_cache_has_it(robot, cache, monkeypatch):
    """Fewer than COMPILED_MIN poses never wait for a compile: with an empty cache numpy
    evaluates and the kernel's compile is left to the background; once the cache holds it,
    a small batch is the kernel's."""
    jobs = []
    monkeypatch.setattr(kernel_cache, "_spawn", lambda batch: jobs.extend(batch))
    poses, deltas = _poses(_compiled.COMPILED_MIN - 1)
    out = legs_and_ratios(robot, poses, deltas)
    ref = robot.evaluate(poses, deltas)
    for key in ref:
        assert np.array_equal(out[key], ref[key])  # numpy itself
    assert len(jobs) == 1 and jobs[0][0].name.startswith(".job-kinematics_batch-")
    job, fd, *_ = jobs[0]
    try:  # the compile that would have run in the background: done here instead
        kernel_cache.build_job(job, fd)
    finally:
        os.close(fd)
    _forget(monkeypatch)
    small = legs_and_ratios(robot, poses[:10], deltas[:10])
    kernel = _compiled.kernel_for(robot, build=False)
    assert kernel is not None and kernel.compile_s == 0.0  # taken from the cache
    direct = kernel(poses[:10], deltas[:10])
    for key in ref:
        assert np.array_equal(small[key], direct[key])  # the kernel's
    _assert_agree(small, robot.evaluate(poses[:10], deltas[:10]))


@needs_cc
def test_a_large_batch_waits_for_the_compile_a_small_one_left(robot, cache, monkeypatch):
    """A small batch leaves the compile to the background (none at hand); a large one later
    in the same process does not take that for an answer: it compiles the kernel and uses it."""
    monkeypatch.setattr(kernel_cache, "_spawn", lambda batch: None)  # no background here
    poses, deltas = _poses(_compiled.COMPILED_MIN)
    legs_and_ratios(robot, poses[:10], deltas[:10])
    assert _compiled.kernel_for(robot, build=False) is None
    big = legs_and_ratios(robot, poses, deltas)
    kernel = _compiled.kernel_for(robot, build=False)
    assert kernel is not None and kernel.compile_s > 0  # compiled here, for the large batch
    assert np.array_equal(big["legs"], kernel(poses, deltas)["legs"])


def test_emitter_refuses_operations_it_does_not_write():
    x = ca.SX.sym("x", 2)
    with pytest.raises(UnsupportedOperation, match="operation"):
        batch_source(ca.Function("f", [x], [ca.exp(x)]), "f_batch")
    with pytest.raises(UnsupportedOperation, match="dense column"):
        m = ca.SX.sym("m", 2, 2)
        batch_source(ca.Function("g", [m], [m[0, 0]]), "g_batch")


def test_emitter_writes_constants_exactly():
    x = ca.SX.sym("x")
    c = 0.1 + 2.0**-50  # no short decimal form
    src = batch_source(ca.Function("f", [x], [x * c]), "f_batch")
    assert c.hex() in src


@needs_cc
def test_fallback_when_the_cache_folder_cannot_be_made(robot, cache, monkeypatch):
    """A cache path under a regular file (not writable even by root): numpy, no error."""
    blocker = cache / "a-file"
    blocker.write_text("")
    monkeypatch.setenv("HYBRID_OPT_CACHE", str(blocker / "cache"))
    assert _compiled.kernel_for(robot) is None
    _numpy_used(robot)
