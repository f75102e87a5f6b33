"""The compiled-function cache: same numbers as the SX virtual machine, compiled once and
loaded afterwards (also by other processes), safe under concurrent compiles, and a fallback
without a compiler."""

from __future__ import annotations

import hashlib
import json
import logging
import os
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from _cache import fresh_cache, small_function

from hybrid_opt._runtime import kernel_cache as cmod


@pytest.fixture
def cache(tmp_path, monkeypatch):
    return fresh_cache(tmp_path, monkeypatch, "now")  # these tests wait for their compiles


_function = small_function


def test_a_compiled_function_gives_the_sx_numbers(cache):
    f = _function()
    g = cmod.compiled(f)
    assert g is not None and g.class_name() == "External"
    manifest = json.loads(next(cache.glob("kernel-*.json")).read_text())
    assert (cache / manifest["library"]).is_file()
    rng = np.random.default_rng(1)
    for _ in range(5):
        v = rng.normal(size=3)
        np.testing.assert_allclose(np.asarray(g(v)), np.asarray(f(v)), rtol=0, atol=1e-14)
    assert cmod.stats.compiled == 1


def test_compiled_once_then_loaded_by_another_process(cache):
    f = _function()
    assert cmod.compiled(f) is not None
    assert cmod.stats.compiled == 1
    libraries = sorted(cache.glob("*.so"))
    assert len(libraries) == 1
    stamp = libraries[0].stat().st_mtime_ns
    code = textwrap.dedent(
        """
        import casadi as ca
        from hybrid_opt._runtime import kernel_cache as c
        x = ca.SX.sym("x", 3)
        y = ca.vertcat(ca.sin(x[0]) * x[1] * 2.0, ca.sqrt(x[2] ** 2 + 1.0) + x[0] * x[2])
        g = c.compiled(ca.Function("kernel", [x], [y]))
        print(g.class_name(), c.stats.compiled, c.stats.loaded, float(g([1, 2, 3])[0]))
        """
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=os.environ, check=True
    )
    kind, n_compiled, n_loaded, value = out.stdout.split()
    assert (kind, n_compiled, n_loaded) == ("External", "0", "1")
    assert float(value) == pytest.approx(np.sin(1.0) * 2 * 2.0, abs=1e-14)
    assert libraries[0].stat().st_mtime_ns == stamp  # not rebuilt
    # a different function (another geometry, say) gets its own library
    assert cmod.compiled(_function(3.0)) is not None
    assert len(list(cache.glob("*.so"))) == 2


def test_concurrent_compiles_leave_one_whole_library(cache):
    code = textwrap.dedent(
        """
        import casadi as ca
        from hybrid_opt._runtime import kernel_cache as c
        x = ca.SX.sym("x", 3)
        y = ca.vertcat(ca.sin(x[0]) * x[1] * 5.0, ca.sqrt(x[2] ** 2 + 1.0) + x[0] * x[2])
        f = ca.Function("kernel", [x], [y])
        g = c.compiled(f)
        print(g.class_name(), float(g([1, 2, 3])[0]))
        """
    )
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", code], stdout=subprocess.PIPE, text=True, env=os.environ
        )
        for _ in range(4)
    ]
    outs = [p.communicate(timeout=300)[0].split() for p in procs]
    assert all(p.returncode == 0 for p in procs)
    assert all(o[0] == "External" and float(o[1]) == pytest.approx(np.sin(1) * 10) for o in outs)
    names = sorted(p.name for p in cache.iterdir())
    assert len([n for n in names if n.endswith(".so")]) == 1
    assert not [n for n in names if n.startswith(".")]  # no temporary file or folder left


def test_a_corrupt_library_is_rebuilt(cache):
    f = _function()
    assert cmod.compiled(f) is not None
    lib = next(cache.glob("*.so"))
    # truncated, as by a full disk (written beside and renamed: this process has the
    # library mapped, and a library changed in place under its user crashes it)
    part = lib.with_suffix(".bad")
    part.write_bytes(lib.read_bytes()[:1000])
    os.replace(part, lib)
    cmod._LOADED.clear()
    g = cmod.compiled(f)
    assert g is not None and float(g([1, 2, 3])[0]) == pytest.approx(np.sin(1.0) * 4)
    assert cmod.stats.compiled == 2


def test_without_a_compiler_the_sx_function_is_used_after_one_notice(cache, monkeypatch, caplog):
    monkeypatch.setenv("CC", "no-such-compiler")
    monkeypatch.setenv("PATH", str(cache))  # neither gcc nor cc
    with caplog.at_level(logging.WARNING, logger="hybrid_opt._runtime.kernel_cache"):
        assert cmod.compiled(_function()) is None
        assert cmod.compiled(_function(3.0)) is None
    notices = [r for r in caplog.records if "no C compiler" in r.getMessage()]
    assert len(notices) == 1 and "\n" not in notices[0].getMessage()
    assert not cache.exists() or not list(cache.glob("*.so"))


@pytest.mark.parametrize("off", ["0", "false", "No", "off"])
def test_compiling_can_be_turned_off(cache, monkeypatch, off):
    monkeypatch.setenv("HYBRID_OPT_COMPILE", off)
    assert cmod.compiled(_function()) is None
    assert not cache.exists()


def test_a_failed_compile_falls_back_and_is_not_tried_again(cache, monkeypatch, caplog):
    fake = cache.parent / "bin"
    fake.mkdir()
    cc = fake / "gcc"
    calls = cache.parent / "calls"
    cc.write_text(f"#!/bin/sh\necho x >> {calls}\necho 'broken: no' >&2\nexit 1\n")
    cc.chmod(0o755)
    monkeypatch.setenv("CC", str(cc))
    with caplog.at_level(logging.WARNING, logger="hybrid_opt._runtime.kernel_cache"):
        assert cmod.compiled(_function()) is None
        assert cmod.compiled(_function()) is None  # the same function: not compiled again
    assert cmod.stats.fallbacks == 1
    assert "compiling kernel failed (broken: no)" in caplog.text
    assert len(calls.read_text().split()) == 2  # --version once (the key), the compile once
    assert not [p for p in cache.iterdir() if p.suffix == ".so" or p.name.startswith(".")]


def test_the_nlp_takes_the_same_iterates_compiled_and_in_the_virtual_machine(
    cache, monkeypatch, paper
):
    from hybrid_opt.planners import _optimal_nlp as optimal_nlp
    from hybrid_opt.planners._optimal import plan_optimal

    runs = {}
    for mode in ("0", "1"):
        monkeypatch.setenv("HYBRID_OPT_COMPILE", mode)
        optimal_nlp.clear_cache()
        result = plan_optimal(paper)
        nlp = next(iter(optimal_nlp._CACHE.values()))
        runs[mode] = (result, nlp.kernels)
    optimal_nlp.clear_cache()
    (sx, sx_kind), (cc, cc_kind) = runs["0"], runs["1"]
    assert (sx_kind, cc_kind) == ("sx", "compiled")
    assert [r.iterations for r in sx.info.rounds] == [r.iterations for r in cc.info.rounds]
    np.testing.assert_allclose(cc.info.c_delta, sx.info.c_delta, rtol=0, atol=1e-9)
    np.testing.assert_allclose(cc.info.c_off, sx.info.c_off, rtol=0, atol=1e-9)


def test_the_nlp_compiles_its_kernels_without_derivatives(cache, paper):
    """The NLP differentiates its kernels itself (planners/_nlp_derivatives.py): each of the
    point kernel's three functions (value, Jacobian, Hessian) is a library of its own, and a
    second build loads them all."""
    from hybrid_opt.paths import sample_u
    from hybrid_opt.planners import _optimal_nlp as on

    st = on.Structure(
        on.robot_fingerprint(paper.robot),
        tuple(sample_u(11)),
        paper.optimal.delta_control_points,
        paper.optimal.offset_control_points,
        False,
        "smooth",
        50,
    )
    nlp = on.OptimalNLP(paper.robot, st)
    assert nlp.kernels == "compiled"
    manifests = {p.name.split("-")[0]: json.loads(p.read_text()) for p in cache.glob("*.json")}
    assert {"point", "point_jac", "point_hess"} <= set(manifests)
    assert all((cache / m["library"]).is_file() for m in manifests.values())
    compiled = cmod.stats.compiled
    assert on.OptimalNLP(paper.robot, st).kernels == "compiled"
    assert cmod.stats.compiled == compiled  # loaded, not compiled again


def test_cache_dir_follows_the_environment(monkeypatch, tmp_path):
    monkeypatch.delenv("HYBRID_OPT_CACHE", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cmod.cache_dir() == tmp_path / "xdg" / "hybrid_opt"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert cmod.cache_dir() == tmp_path / "home" / ".cache" / "hybrid_opt"
    monkeypatch.setenv("HYBRID_OPT_CACHE", str(tmp_path / "mine"))
    assert cmod.cache_dir() == tmp_path / "mine"


def test_a_library_that_cannot_be_loaded_is_rebuilt(cache, caplog):
    """Its checksum matches the manifest but the loader refuses it (another machine's, on a
    shared home folder): rebuilt, not the SX VM from then on."""
    f = _function(7.0)
    assert cmod.compiled(f) is not None
    lib = next(cache.glob("*.so"))
    manifest = next(cache.glob("kernel-*.json"))
    junk = lib.with_suffix(".junk")
    junk.write_bytes(b"not a library at all" * 100)
    os.replace(junk, lib)
    record = json.loads(manifest.read_text())
    record["sha256"] = hashlib.sha256(lib.read_bytes()).hexdigest()
    manifest.write_text(json.dumps(record))
    cmod._LOADED.clear()
    with caplog.at_level(logging.WARNING, logger="hybrid_opt._runtime.kernel_cache"):
        g = cmod.compiled(f)
    assert g is not None and float(g([1, 2, 3])[0]) == pytest.approx(np.sin(1.0) * 14)
    assert "loading" in caplog.text and "rebuilt" in caplog.text
    assert cmod.stats.compiled == 2


def test_the_key_names_the_machine_and_the_compiler(monkeypatch):
    f = _function()
    key = cmod._function_key(f)
    monkeypatch.setattr(cmod.platform, "machine", lambda: "aarch64")
    assert cmod._function_key(f) != key
    monkeypatch.undo()
    monkeypatch.setattr(cmod, "_compiler_id", lambda cc: "clang version 99")
    assert cmod._function_key(f) != key


def test_a_relative_xdg_folder_or_no_home_is_not_followed(monkeypatch, tmp_path):
    monkeypatch.delenv("HYBRID_OPT_CACHE", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/cache")
    monkeypatch.setenv("HOME", str(tmp_path))
    assert cmod.cache_dir() == tmp_path / ".cache" / "hybrid_opt"
    monkeypatch.setenv("HOME", "")
    folder = cmod.cache_dir()
    assert folder.is_absolute() and folder.parent == Path(tempfile.gettempdir())


def test_the_leg_rates_are_compiled_optimised_and_keyed_by_their_flags(cache, monkeypatch):
    """The ``fast`` objective's leg rates at -O1 (their Hessian is most of a ``fast``
    solve's function time), everything else at -O0; the flags are in the key."""
    commands = []
    real = subprocess.run

    def recording(cmd, *args, **kwargs):
        if cmd and str(cmd[0]).endswith(("gcc", "cc", "clang")) and "-shared" in cmd:
            commands.append(cmd)
        return real(cmd, *args, **kwargs)

    monkeypatch.setattr(cmod.subprocess, "run", recording)
    x = ca.SX.sym("x", 2)
    rates = ca.Function("leg_rates", [x], [ca.sin(x) * x[0]])
    other = ca.Function("kernel", [x], [ca.sin(x) * x[0]])
    assert cmod.compiled(rates) is not None and cmod.compiled(other) is not None
    assert [c[1] for c in commands] == ["-O1", "-O0"]
    key = cmod._function_key(rates)
    monkeypatch.setattr(cmod, "FLAGS_FOR", {})
    assert cmod._function_key(rates) != key


def test_a_function_on_the_virtual_machine_is_mapped_on_threads(cache, monkeypatch):
    """SX functions map on two threads where the process has two processors (the same
    values), a compiled one serially; no columns, the function itself."""
    f = _function()
    monkeypatch.setattr(cmod, "vm_threads", lambda: 2)
    assert cmod.mapped(f, 8).class_name() == "ThreadMap"
    x = np.random.default_rng(5).normal(size=(3, 7))  # an odd count: a helper around one
    np.testing.assert_array_equal(np.asarray(cmod.mapped(f, 7)(x)), np.asarray(f.map(7)(x)))
    g = cmod.compiled(f)
    assert g is not None and cmod.mapped(g, 8).class_name() == "Map"
    monkeypatch.setattr(cmod, "vm_threads", lambda: 1)
    assert cmod.mapped(f, 8).class_name() == "Map"
    assert cmod.mapped(f, 0) is f


def test_threads_where_the_system_cannot_say_the_processors_affinity(monkeypatch):
    monkeypatch.delattr(cmod.os, "sched_getaffinity", raising=False)
    monkeypatch.setattr(cmod.os, "cpu_count", lambda: 8)
    assert cmod.vm_threads() == 2
    monkeypatch.setattr(cmod.os, "cpu_count", lambda: None)
    assert cmod.vm_threads() == 1


def test_compiled_kernel_derivatives_give_the_sx_numbers(cache):
    """Each kernel's value, Jacobian and Hessian compiled (the leg rates' at -O1, the static
    forces' with two differentiated inputs) against the same SX functions at random points."""
    import hybrid_opt as ho
    from conftest import PROBLEMS
    from hybrid_opt.planners._nlp_derivatives import differentiated
    from hybrid_opt.planners._optimal_nlp import OptimalNLP

    payload = ho.load_problem(PROBLEMS / "payload.yaml")
    kernels = [
        differentiated(OptimalNLP._rate_function(payload.robot, 1), 1),
        differentiated(
            OptimalNLP._statics_function(payload.robot, 3, payload.load.statics_key()), 2
        ),
    ]
    rng = np.random.default_rng(11)
    for kernel in kernels:
        for fn in kernel.functions():
            g = cmod.compiled(fn)
            assert g is not None and g.class_name() == "External"
            for _ in range(3):
                args = [rng.normal(scale=0.1, size=fn.size_in(i)) for i in range(fn.n_in())]
                args[min(1, fn.n_in() - 1)] += 1.0  # away from the zero pose's special cases
                want, got = np.asarray(ca.densify(fn(*args))), np.asarray(ca.densify(g(*args)))
                assert np.isfinite(want).all() and np.abs(want).max() > 0
                np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)


def test_a_batch_kernel_gives_the_virtual_machines_numbers_bit_for_bit(cache, paper):
    """The batch form (a loop over points, no fused multiply-add) of the timing stage's leg
    derivatives and of a small function: the SX virtual machine's numbers exactly, at every
    point of a batch whose length is not a multiple of the lanes; a library of its own form,
    loaded again from the cache by the next process."""
    rng = np.random.default_rng(7)
    fn = paper.robot.casadi_leg_derivatives
    kernel = cmod.batched(fn)
    assert kernel is not None and kernel.library.name.startswith("leg_derivatives_batch-")
    n = 1001
    q = np.zeros((n, 9))
    q[:, :6] = rng.normal(size=(n, 6)) * [5, 5, 5, 0.02, 0.02, 0.02]
    q[:, 6:] = rng.uniform(0, 1, (n, 3))
    dq, ddq = rng.normal(size=(n, 9)), rng.normal(size=(n, 9))
    got = kernel(q, dq, ddq)
    want = fn.map(n)(q.T, dq.T, ddq.T)
    for a, b in zip(got, want, strict=True):
        assert a.shape == (n, 9)
        assert np.array_equal(a, np.asarray(b).T)  # bit for bit
    small = _function()
    x = rng.normal(size=(7, 3))
    (y,) = cmod.batched(small)(x)
    assert np.array_equal(y, np.asarray(small.map(7)(x.T)).T)
    assert cmod.compiled(small) is not None  # CasADi's form: a library of its own
    assert len(list(cache.glob("kernel_batch-*.so"))) == len(list(cache.glob("kernel-*.so"))) == 1
    cmod._LOADED.clear()  # a new process: loaded, not compiled
    before = cmod.stats.compiled
    assert cmod.batched(fn) is not None and cmod.stats.compiled == before
    with pytest.raises(ValueError, match="shape"):
        kernel(q[:, :8], dq, ddq)


@pytest.mark.parametrize("mode", ["now", "background"])
def test_a_function_the_emitter_cannot_write_has_no_batch_kernel(
    tmp_path, monkeypatch, caplog, mode
):
    """Not compiled, and in the background not even scheduled: one notice, no job."""
    folder = fresh_cache(tmp_path, monkeypatch, mode)
    x = ca.SX.sym("x", 2)
    with caplog.at_level(logging.WARNING):
        assert cmod.batched(ca.Function("expo", [x], [ca.exp(x)])) is None
    assert any("compiling expo_batch failed" in r.getMessage() for r in caplog.records)
    assert not list(folder.glob("*.so")) and not list(folder.glob(".job-*"))
    assert cmod.stats.scheduled == 0


def test_a_robot_pickles_without_its_batch_kernel(cache, paper):
    """A robot that loaded its leg-derivative kernel pickles (a path's recipe, a batch's
    problem) without it: the process that unpickles it looks the kernel up in its own cache,
    whose digests it checks, and gets the same numbers."""
    import pickle

    from hybrid_opt.kinematics import Robot

    robot = paper.robot
    assert robot._leg_derivatives_batch is not None
    back = pickle.loads(pickle.dumps(robot))
    assert isinstance(back, Robot) and "_leg_derivatives_batch" not in back.__dict__
    q = np.zeros((5, 9))
    q[:, 6:] = 0.5
    dq = np.random.default_rng(2).normal(size=(5, 9))
    for a, b in zip(back.leg_derivatives(q, dq, dq), robot.leg_derivatives(q, dq, dq), strict=True):
        assert np.array_equal(a, b)
    assert back._leg_derivatives_batch is not None  # loaded here, from the cache


def test_a_sine_and_cosine_of_an_overwritten_entry_are_not_paired(cache):
    """CasADi may write sin(x) over x's own work entry: a cosine read after it is of sin(x),
    not of x, and must not take the sine's sincos partner."""
    x = ca.SX.sym("x")
    v = np.linspace(-3, 3, 9)[:, None]
    for f in (
        ca.Function("cs", [x], [ca.cos(ca.sin(x))]),
        ca.Function("sc", [x], [ca.sin(ca.cos(x))]),
    ):
        (y,) = cmod.batched(f)(v)
        assert np.array_equal(y, np.asarray(f.map(9)(v.T)).T), f.name()


def test_a_build_clears_old_temporaries_but_not_jobs_or_failure_notes(cache):
    """What a killed compile left (a build folder, a temporary file) older than an hour goes
    at the next build; a job file (its compile may wait an hour for its command) and a
    failure note (kept a day) stay."""
    cache.mkdir(parents=True, exist_ok=True)
    old = time.time() - 2 * cmod._STALE_S
    left = [
        cache / ".build-dead",
        cache / ".x.so.tmp",
        cache / ".job-k.json",
        cache / ".failed-k.txt",
    ]
    left[0].mkdir()
    for p in left[1:]:
        p.write_text("")
    for p in left:
        os.utime(p, (old, old))
    assert cmod.compiled(_function(41.0)) is not None  # a build
    assert [p.exists() for p in left] == [False, False, True, True]


def test_a_remembered_function_is_built_once_and_read_back(cache):
    """``remembered``: built and stored at the first call, read back (not built) by a later
    one with the same parts; other parts, or a file that does not read back as the function
    named, build it again."""
    built = []

    def build():
        built.append(1)
        return small_function(5.0)

    first = cmod.remembered("kernel", [b"source", "digest"], build)
    again = cmod.remembered("kernel", [b"source", "digest"], build)
    assert len(built) == 1 and again.serialize() == first.serialize()
    (stored,) = cache.glob("kernel-*.casadi")
    cmod.remembered("kernel", [b"source changed", "digest"], build)
    assert len(built) == 2 and len(list(cache.glob("kernel-*.casadi"))) == 2
    stored.write_text("not a function")
    cmod.remembered("kernel", [b"source", "digest"], build)
    assert len(built) == 3


def test_a_remembered_file_that_does_not_match_its_digest_is_not_read(cache):
    """The stored file's first line is the SHA-256 of the rest: one character changed in the
    serialised function, or the file cut short, and it is built again (never deserialised:
    a damaged serialisation can read back as another function, or crash when evaluated);
    without parts it is built and nothing is stored."""
    built = []

    def build():
        built.append(1)
        return small_function(5.0)

    cmod.remembered("kernel", [b"source"], build)
    (stored,) = cache.glob("kernel-*.casadi")
    text = stored.read_text()
    check, _, body = text.partition("\n")
    assert check == hashlib.sha256(body.encode()).hexdigest()
    k = len(check) + 1 + len(body) // 2
    stored.write_text(text[:k] + ("1" if text[k] != "1" else "2") + text[k + 1 :])
    fn = cmod.remembered("kernel", [b"source"], build)
    x = [0.5, 2.0, -1.0]
    assert len(built) == 2 and np.array_equal(fn(x).full(), small_function(5.0)(x).full())
    assert stored.read_text() == text  # written again, whole
    stored.write_text(text[:-1])
    cmod.remembered("kernel", [b"source"], build)
    assert len(built) == 3 and stored.read_text() == text
    before = sorted(p.name for p in cache.iterdir())
    cmod.remembered("other", None, build)
    assert len(built) == 4 and sorted(p.name for p in cache.iterdir()) == before
