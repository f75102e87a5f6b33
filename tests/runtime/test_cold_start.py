"""Background compiles (the default ``HYBRID_OPT_COMPILE``): the command goes on with the
SX function while a detached process fills the cache; concurrent first runs compile each
library once; a cache folder that cannot be written, or one on a full file system, degrades
to the virtual machine with one notice; a cold cache never changes a result."""

from __future__ import annotations

import json
import logging
import os
import shutil
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from _cache import fresh_cache, small_function

from conftest import PROBLEMS
from hybrid_opt._runtime import kernel_cache as cmod

needs_tcc = pytest.mark.skipif(shutil.which("tcc") is None, reason="no tcc")

#: how long a background compile of the small test function may take (s)
WAIT_S = 120


@pytest.fixture
def cache(tmp_path, monkeypatch):
    return fresh_cache(tmp_path, monkeypatch, "background")


_function = small_function


def _wait(folder: Path) -> None:
    end = time.monotonic() + WAIT_S
    while cmod.pending_jobs(folder):
        assert time.monotonic() < end, "a background compile did not finish"
        time.sleep(0.1)


def test_the_first_call_goes_on_and_a_later_one_loads_the_library(cache):
    f = _function()
    assert cmod.compile_mode() == "background"
    assert cmod.compiled(f) is None  # the caller keeps the SX one
    assert cmod.stats.scheduled == 1 and cmod.stats.compiled == 0  # not compiled here
    assert len(cmod.pending_jobs(cache)) == 1
    assert cmod.compiled(f) is None  # under way: not scheduled again
    assert cmod.stats.scheduled == 1
    _wait(cache)
    g = cmod.compiled(f)
    assert g is not None and g.class_name() == "External"
    assert (cmod.stats.compiled, cmod.stats.loaded) == (0, 1)  # built by the other process
    for v in np.random.default_rng(3).normal(size=(5, 3)):
        np.testing.assert_allclose(np.asarray(g(v)), np.asarray(f(v)), rtol=0, atol=1e-14)
    names = [p.name for p in cache.iterdir()]
    assert not [n for n in names if n.startswith(".")]  # no job, no temporary left


def test_concurrent_first_runs_compile_each_library_once(cache):
    """Four processes need the same library of an empty cache at once: one schedules the
    compile, the others go on; one library, and every later process loads it."""
    code = textwrap.dedent(
        """
        import casadi as ca
        from hybrid_opt._runtime import kernel_cache as c
        x = ca.SX.sym("x", 3)
        y = ca.vertcat(ca.sin(x[0]) * x[1] * 5.0, ca.sqrt(x[2] ** 2 + 1.0) + x[0] * x[2])
        f = ca.Function("kernel", [x], [y])
        g = c.compiled(f)
        print("none" if g is None else g.class_name(), c.stats.scheduled)
        """
    )
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", code], stdout=subprocess.PIPE, text=True, env=os.environ
        )
        for _ in range(4)
    ]
    outs = [p.communicate(timeout=120)[0].split() for p in procs]
    assert all(p.returncode == 0 for p in procs)
    assert sum(int(o[1]) for o in outs) == 1  # one compile scheduled among the four
    _wait(cache)
    assert len(list(cache.glob("kernel-*.so"))) == 1
    again = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=os.environ, check=True
    )
    assert again.stdout.split() == ["External", "0"]


def test_a_cache_folder_that_cannot_be_made_degrades_with_one_notice(
    cache, monkeypatch, tmp_path, caplog
):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    monkeypatch.setenv("HYBRID_OPT_CACHE", str(blocker / "cache"))
    with caplog.at_level(logging.WARNING, logger="hybrid_opt._runtime.kernel_cache"):
        assert cmod.compiled(_function(2.0)) is None
        assert cmod.compiled(_function(3.0)) is None
    notices = [r for r in caplog.records if "virtual machine is used" in r.getMessage()]
    assert len(notices) == 1
    assert cmod.stats.fallbacks == 2 and cmod.stats.scheduled == 0


@pytest.fixture
def full_folder(tmp_path):
    """A 64 KiB tmpfs filled to its last block: a cache folder on a full file system
    (mounting needs root; skipped where it cannot be mounted)."""
    where = tmp_path / "full"
    where.mkdir()
    mount = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(where)],
        capture_output=True,
        text=True,
    )
    if mount.returncode:
        pytest.skip(f"no small tmpfs can be mounted here: {mount.stderr.strip()}")
    try:
        with open(where / "filler", "wb", buffering=0) as fh:
            try:
                while True:
                    fh.write(b"\0" * 4096)
            except OSError:  # no space left: full
                pass
        yield where
    finally:
        subprocess.run(["umount", "-l", str(where)], capture_output=True)


@pytest.mark.parametrize("mode", ["now", "background"])
@pytest.mark.parametrize("quick", [False, True])
def test_a_full_cache_folder_degrades_with_one_notice(
    full_folder, monkeypatch, tmp_path, caplog, mode, quick
):
    """No space left on the cache's file system: every kernel falls back to the virtual
    machine (or its uncompiled form) with one notice in all, and nothing is left behind."""
    if quick and shutil.which("tcc") is None:
        pytest.skip("no tcc")
    folder = fresh_cache(tmp_path, monkeypatch, mode)
    monkeypatch.setenv("HYBRID_OPT_CACHE", str(full_folder / "cache"))
    if quick:
        monkeypatch.setenv("HYBRID_OPT_QUICK_CC", shutil.which("tcc"))
    with caplog.at_level(logging.WARNING, logger="hybrid_opt._runtime.kernel_cache"):
        assert cmod.compiled(_function(2.0)) is None
        assert cmod.compiled(_function(3.0)) is None
        assert cmod.batched(_function(4.0)) is None
    notices = [r.getMessage() for r in caplog.records]
    assert len(notices) == 1 and "No space left on device" in notices[0], notices
    assert cmod.stats.fallbacks == 3 and cmod.stats.compiled == cmod.stats.scheduled == 0
    assert not list((full_folder / "cache").glob("*"))  # nothing half-written
    assert not folder.exists()


def _target(cache: Path, f: ca.Function) -> Path:

    key = cmod._function_key(f)
    return cache / f"{f.name()}-{key}.so"


def test_a_dead_compile_is_scheduled_again(cache):
    """A job file whose lock nobody holds (its process was killed) does not block the
    compile: the next process that needs the library replaces it."""
    g = _function(6.0)
    cache.mkdir(parents=True, exist_ok=True)
    stale = cmod._job_path(_target(cache, g))
    stale.write_text("{}")  # no process holds its lock
    assert cmod.compiled(g) is None
    assert cmod.stats.scheduled == 1  # replaced by a live job
    _wait(cache)
    assert cmod.compiled(g) is not None


def test_a_failed_background_compile_is_told_once_and_not_retried(cache, monkeypatch, caplog):
    """The compiler fails in the background: a note with its reason is left, and the next
    process says so once and stays on the virtual machine instead of compiling again."""
    f = _function(8.0)
    monkeypatch.setenv("CC", "/bin/false")  # a compiler that always fails, here and there
    assert cmod.compiled(f) is None
    _wait(cache)
    failed = list(cache.glob(".failed-*.txt"))
    assert len(failed) == 1 and failed[0].read_text().strip()
    monkeypatch.setattr(cmod, "_FAILED", set())
    with caplog.at_level(logging.WARNING, logger="hybrid_opt._runtime.kernel_cache"):
        assert cmod.compiled(f) is None
        assert cmod.compiled(f) is None
    assert cmod.stats.scheduled == 1  # not scheduled again
    told = [r for r in caplog.records if "failed in the background" in r.getMessage()]
    assert len(told) == 1


def test_a_job_naming_a_file_outside_the_cache_is_refused(cache):
    cache.mkdir(parents=True, exist_ok=True)
    job = cache / ".job-evil.json"
    job.write_text(json.dumps({"function": "", "target": "../x.so",
                               "manifest": "../x.json"}))  # fmt: skip
    with pytest.raises(ValueError, match="not a job of the kernel cache"):
        cmod.build_job(job)
    assert not (cache.parent / "x.so").exists() and not job.exists()


def test_a_job_naming_a_library_of_another_form_is_refused(cache):
    """A job whose target is named for the other form (or another function) is not built:
    a batch loop would otherwise stand where a CasADi library is looked for."""
    cache.mkdir(parents=True, exist_ok=True)
    f = _function(51.0)
    key = "0" * 24
    for form, target in (("batch", f"kernel-{key}.so"), ("casadi", f"kernel_batch-{key}.so")):
        job = cache / f".job-{form}.json"
        spec = {"function": f.serialize(), "name": "kernel", "form": form, "target": target,
                "manifest": f"kernel-{key}.json"}  # fmt: skip
        job.write_text(json.dumps(spec))
        with pytest.raises(ValueError, match=f"not a {form} library"):
            cmod.build_job(job)
        assert not (cache / target).exists() and not job.exists()


def _numbers(summary: dict) -> dict:
    """summary.json's results without the times (they differ from run to run)."""
    out = {}

    def walk(prefix, v):
        if isinstance(v, dict):
            for k, w in v.items():
                walk(f"{prefix}.{k}", w)
        elif isinstance(v, list):
            for k, w in enumerate(v):
                walk(f"{prefix}[{k}]", w)
        elif not any(t in prefix for t in ("time_s", "solve_time", "build_time")):
            out[prefix] = v

    walk("", summary["results"])
    return out


@pytest.mark.parametrize("quick", ["0", pytest.param("tcc", marks=needs_tcc)])
def test_a_cold_cache_gives_the_warm_caches_results(tmp_path, quick):
    """The paper's optimal solve with an empty cache (the SX functions, or the quick
    compiler's libraries; the optimised ones compile in the background) and again once they
    are in (the compiled kernels): summary.json's numbers equal to 1e-9."""
    cache = tmp_path / "cache"
    env = {**os.environ, "HYBRID_OPT_CACHE": str(cache), "HYBRID_OPT_COMPILE": "background"}
    env["HYBRID_OPT_QUICK_CC"] = quick
    args = [sys.executable, "-m", "hybrid_opt.cli", "solve", str(PROBLEMS / "paper.yaml")]
    args += ["--method", "optimal", "--no-plots"]
    subprocess.run([*args, "--out", str(tmp_path / "cold")], env=env, check=True,
                   capture_output=True, start_new_session=True)  # fmt: skip
    assert cmod.pending_jobs(cache)  # the compiles were left to the background
    if quick != "0":  # the quick compiler's, built in the command (gcc's may follow at once)
        assert list(cache.glob("point-*.so"))
    _wait(cache)
    assert len(list(cache.glob("point-*.so"))) == 1  # gcc's; a quick one removed once it is in
    subprocess.run([*args, "--out", str(tmp_path / "warm")], env=env, check=True,
                   capture_output=True)  # fmt: skip
    assert not cmod.pending_jobs(cache)
    cold = _numbers(json.loads((tmp_path / "cold" / "summary.json").read_text()))
    warm = _numbers(json.loads((tmp_path / "warm" / "summary.json").read_text()))
    assert cold.keys() == warm.keys()
    for k, a in cold.items():
        b = warm[k]
        if isinstance(a, float) and isinstance(b, float):
            assert b == pytest.approx(a, rel=1e-9, abs=1e-9), k
        else:
            assert a == b, k


_HOLDER = textwrap.dedent(
    """
    import sys, time
    import casadi as ca
    from hybrid_opt._runtime import kernel_cache as c
    x = ca.SX.sym("x", 3)
    f = ca.Function("kernel", [x], [ca.sin(x[0]) * x[1] * float(sys.argv[1])])
    assert c.compiled(f) is None and c.stats.scheduled == 1
    print("scheduled", flush=True)
    time.sleep(float(sys.argv[2]))
    """
)


def _holder(cache: Path, scale: float, live_s: float, **env) -> subprocess.Popen:
    """A command (a session of its own, as a terminal's) that schedules a compile and then
    lives ``live_s`` seconds."""
    base = {k: v for k, v in os.environ.items() if k != "HYBRID_OPT_COMPILE_WAIT"}
    base["HYBRID_OPT_QUICK_CC"] = "0"  # the background's own behaviour
    proc = subprocess.Popen(
        [sys.executable, "-c", _HOLDER, str(scale), str(live_s)],
        env={**base, "HYBRID_OPT_CACHE": str(cache), "HYBRID_OPT_COMPILE": "background", **env},
        stdout=subprocess.PIPE, text=True, start_new_session=True,
    )  # fmt: skip
    assert proc.stdout.readline().strip() == "scheduled"
    return proc


def test_a_background_compile_waits_for_the_command_to_end(tmp_path):
    """The compile starts once the command that scheduled it has ended, not beside it."""
    cache = tmp_path / "cache"
    proc = _holder(cache, 11.0, 4.0)
    time.sleep(3.0)  # a small compile takes well under a second
    assert cmod.pending_jobs(cache) and not list(cache.glob("kernel-*.so"))
    assert proc.wait(timeout=60) == 0
    _wait(cache)
    assert len(list(cache.glob("kernel-*.so"))) == 1


def test_a_long_command_gets_its_compile_after_the_wait(tmp_path):
    cache = tmp_path / "cache"
    proc = _holder(cache, 12.0, 60.0, HYBRID_OPT_COMPILE_WAIT="0.5")
    try:
        _wait(cache)  # while the command still runs
        assert proc.poll() is None
        assert len(list(cache.glob("kernel-*.so"))) == 1
    finally:
        proc.kill()
        proc.wait()


def test_compiles_scheduled_together_go_to_one_process(cache, monkeypatch):
    """An NLP's kernels: one background process for all of them, started when the block
    ends, and every library built."""
    spawned = []
    spawn = cmod._spawn

    def recorded(jobs):
        spawned.append([job.name for job, *_ in jobs])
        spawn(jobs)

    monkeypatch.setattr(cmod, "_spawn", recorded)
    f, g = _function(21.0), _function(22.0)
    with cmod.together():
        assert cmod.compiled(f) is None and cmod.compiled(g) is None
        assert spawned == []  # not yet
    assert len(spawned) == 1 and len(spawned[0]) == 2
    assert cmod.stats.scheduled == 2
    _wait(cache)
    assert cmod.compiled(f) is not None and cmod.compiled(g) is not None
    assert cmod.stats.compiled == 0  # both built by the other process


def test_after_a_compile_that_died_the_next_starts_at_once(tmp_path):
    """A compile killed with its command (a container's end) left its job: the next command's
    compile replaces it and starts at once, beside the command, instead of waiting for an end
    that would kill it again; a dead job is not a pending one."""
    cache = tmp_path / "cache"
    cache.mkdir()
    x = ca.SX.sym("x", 3)
    f = ca.Function("kernel", [x], [ca.sin(x[0]) * x[1] * 13.0])  # the holder's function
    stale = cmod._job_path(_target(cache, f))
    stale.write_text("{}")  # nobody holds its lock
    assert cmod.pending_jobs(cache) == []
    proc = _holder(cache, 13.0, 90.0, HYBRID_OPT_COMPILE_WAIT="80")  # a wait it must skip
    try:
        end = time.monotonic() + 30.0  # a small compile takes a few seconds at most
        while cmod.pending_jobs(cache):
            assert time.monotonic() < end, "the compile waited for the command"
            time.sleep(0.1)
        assert proc.poll() is None  # built while the command still runs
        assert len(list(cache.glob("kernel-*.so"))) == 1
    finally:
        proc.kill()
        proc.wait()


def test_a_batch_kernel_is_compiled_in_the_background_too(cache):
    """A batch kernel the cache lacks is not waited for: its job says its form, and the
    background process builds the loop, loaded by the next call."""
    f = _function()
    assert cmod.batched(f) is None
    (job,) = cmod.pending_jobs(cache)
    assert json.loads(job.read_text())["form"] == "batch"
    _wait(cache)
    kernel = cmod.batched(f)
    assert kernel is not None and kernel.library.name.startswith("kernel_batch-")
    x = np.random.default_rng(4).normal(size=(5, 3))
    assert np.array_equal(kernel(x)[0], np.asarray(f.map(5)(x.T)).T)
    assert cmod.stats.compiled == 0  # built by the other process


@pytest.mark.parametrize("quick", ["0", pytest.param("tcc", marks=needs_tcc)])
def test_a_kernel_asked_for_later_is_taken_up_once_compiled_never_the_quick_one(
    cache, monkeypatch, quick
):
    """``batched_later`` (the workspace's kernels, numpy meanwhile): no quick library even
    with a quick compiler, one lookup per place while the compile runs, and the optimised
    library once the background has put it in place (a long command takes it up)."""
    monkeypatch.setenv("HYBRID_OPT_QUICK_CC", quick)
    monkeypatch.setattr(cmod, "_LATER", {})
    made = []

    def make():
        made.append(1)
        return _function(3.0)

    place = (str(cache), "test")
    assert cmod.batched_later(place, make, ask=False) is None and not made
    assert cmod.batched_later(place, make) is None and len(made) == 1
    assert cmod.stats.quick == 0 and len(cmod.pending_jobs(cache)) == 1
    assert cmod.batched_later(place, make) is None and len(made) == 1  # not yet asked again
    _wait(cache)
    monkeypatch.setattr(cmod, "RECHECK_S", 0.0)
    kernel = cmod.batched_later(place, make, ask=False)
    assert kernel is not None and not kernel.quick and len(made) == 2
    assert cmod.batched_later(place, make) is kernel and len(made) == 2


@needs_tcc
def test_the_quick_compiler_builds_a_missing_library_in_the_command(cache, monkeypatch, caplog):
    """With a quick compiler, a library the cache lacks is built at once (the virtual
    machine's numbers), while the optimised one still goes to the background; a later
    process takes the optimised one. A quick compiler that fails is told once and the SX
    function is used."""
    monkeypatch.setenv("HYBRID_OPT_QUICK_CC", "tcc")
    f = _function(31.0)
    g = cmod.compiled(f)
    assert g is not None and g.class_name() == "External"
    assert (cmod.stats.quick, cmod.stats.compiled, cmod.stats.scheduled) == (1, 0, 1)
    for v in np.random.default_rng(8).normal(size=(5, 3)):
        assert np.array_equal(np.asarray(g(v)), np.asarray(f(v)))  # bit for bit
    quick_library = set(cache.glob("kernel-*.so"))
    assert len(quick_library) == 1
    kernel = cmod.batched(f)  # the batch form too: one point per step, plain doubles
    assert kernel is not None and cmod.stats.quick == 2 and cmod.stats.scheduled == 2
    x = np.random.default_rng(9).normal(size=(7, 3))
    assert np.array_equal(kernel(x)[0], np.asarray(f.map(7)(x.T)).T)
    _wait(cache)
    monkeypatch.setattr(cmod, "_LOADED", {})  # a new process
    assert cmod.compiled(f) is not None
    assert cmod.stats.quick == 2 and cmod.stats.scheduled == 2  # loaded, nothing built
    optimised = set(cache.glob("kernel-*.so"))
    assert len(optimised) == 1 and not optimised & quick_library  # the quick one removed
    false = shutil.which("false")
    if false is None:
        return
    monkeypatch.setenv("HYBRID_OPT_QUICK_CC", false)
    monkeypatch.setattr(cmod, "_NOTICE", {"given": False})
    with caplog.at_level(logging.WARNING):
        assert cmod.compiled(_function(32.0)) is None and cmod.compiled(_function(33.0)) is None
    told = [r for r in caplog.records if "quick compiler failed" in r.getMessage()]
    assert len(told) == 1
    _wait(cache)


@needs_tcc
def test_a_quick_library_that_disagrees_with_the_virtual_machine_is_not_used(
    cache, monkeypatch, caplog, tmp_path
):
    """A quick compiler that miscompiles (here tcc told that sin is cos) is caught by the
    check against the virtual machine: its library is removed, one notice, the SX function
    is used, and the optimised compile still goes to the background."""
    wrong = tmp_path / "wrongcc"
    wrong.write_text(f'#!/bin/sh\nexec {shutil.which("tcc")} -Dsin=cos "$@"\n')
    wrong.chmod(0o755)
    monkeypatch.setenv("HYBRID_OPT_QUICK_CC", str(wrong))
    with caplog.at_level(logging.WARNING):
        assert cmod.compiled(_function(61.0)) is None
    assert any("disagrees with the virtual machine" in r.getMessage() for r in caplog.records)
    assert not list(cache.glob("kernel-*.so")) and not list(cache.glob("kernel-*.json"))
    assert cmod.stats.scheduled == 1
    _wait(cache)


@needs_tcc
def test_quick_batch_kernels_of_the_robot_give_the_virtual_machines_numbers(
    cache, monkeypatch, paper, caplog
):
    """The scalar form tcc compiles, on the timing stage's leg derivatives and the sampled
    checks' kinematics (sines, cosines, their pairs, doubling, negation, quotients): built in
    the command, accepted by the check, the virtual machine's numbers bit for bit; a large
    kinematics batch does not settle for the quick kernel but compiles the optimised one."""
    from hybrid_opt.kinematics import _compiled

    monkeypatch.setenv("HYBRID_OPT_QUICK_CC", "tcc")
    monkeypatch.setattr(_compiled, "_KERNELS", {})
    monkeypatch.setattr(cmod, "_spawn", lambda batch: None)  # no background here
    rng = np.random.default_rng(11)
    fn = paper.robot.casadi_leg_derivatives
    with caplog.at_level(logging.WARNING):
        kernel = cmod.batched(fn)
    assert kernel is not None and kernel.quick and cmod.stats.quick == 1
    assert not [r for r in caplog.records if "disagrees" in r.getMessage()]
    q = np.zeros((257, 9))
    q[:, :6] = rng.normal(size=(257, 6)) * [5, 5, 5, 0.02, 0.02, 0.02]
    q[:, 6:] = rng.uniform(0, 1, (257, 3))
    dq, ddq = rng.normal(size=(257, 9)), rng.normal(size=(257, 9))
    for a, b in zip(kernel(q, dq, ddq), fn.map(257)(q.T, dq.T, ddq.T), strict=True):
        assert np.array_equal(a, np.asarray(b).T)
    small = _compiled.kernel_for(paper.robot, build=False)
    assert small is not None and small._batch.quick
    big = _compiled.kernel_for(paper.robot, build=True)
    assert big is not None and not big._batch.quick and big.compile_s > 0
    poses = rng.uniform(-1, 1, (64, 6)) * [30, 30, 30, 0.2, 0.2, 0.2]
    deltas = rng.uniform(0, 1, (64, 3))
    for key, value in small(poses, deltas).items():
        assert np.array_equal(value, big(poses, deltas)[key])


@needs_tcc
def test_a_quick_compiler_that_hangs_is_given_up_once(cache, monkeypatch, tmp_path):
    """A quick compiler that never answers costs the command one short wait, not one per
    library: it is then off for the process."""
    stuck = tmp_path / "stuckcc"
    stuck.write_text("#!/bin/sh\nsleep 30\n")
    stuck.chmod(0o755)
    monkeypatch.setenv("HYBRID_OPT_QUICK_CC", str(stuck))
    monkeypatch.setattr(cmod, "QUICK_TIMEOUT_S", 0.5)
    t0 = time.monotonic()
    assert cmod.compiled(_function(71.0)) is None
    assert cmod.compiled(_function(72.0)) is None
    assert time.monotonic() - t0 < 5.0 and cmod.quick_compiler() is None
    _wait(cache)


@needs_tcc
def test_after_a_failed_background_compile_the_quick_library_stays_in_use(cache, monkeypatch):
    """gcc's compile failed before (its note stops retries for a day): every lookup in the
    process gets the quick library, not only the first."""
    monkeypatch.setenv("HYBRID_OPT_QUICK_CC", "tcc")
    f = _function(81.0)
    key = cmod._function_key(f)
    cache.mkdir(parents=True, exist_ok=True)
    cmod._failed_path(cache / f"kernel-{key}.so").write_text("gcc: error\n")
    first, second = cmod.compiled(f), cmod.compiled(f)
    assert first is not None and second is first and cmod.stats.scheduled == 0
