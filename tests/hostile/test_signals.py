"""Signals and processes: a signal is honoured from the command's first instruction to its
last (exit 130 SIGINT, 143 SIGTERM, 129 SIGHUP; never 0 after a signal; no traceback; the
outputs already written kept), worker pools die with their parent, and the standard streams
(closed, or in an encoding that cannot write the problem's name) never crash a command.

Each case runs the command in a subprocess; signals are sent at a point the case makes
certain (a hook in the child, a progress line read from its stderr), not after a guessed
delay, except in the start-up sweep, which covers the whole start-up on purpose.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
import tomllib
import uuid
import weakref
from pathlib import Path

import psutil
import pytest
import yaml

from conftest import PROBLEMS, ROOT
from hybrid_opt._runtime import forked
from hybrid_opt.cli import main
from hybrid_opt.runs._batch_engine import cluster_workers

PAPER = str(PROBLEMS / "paper.yaml")
ROBOT = str(PROBLEMS / "robots" / "default.yaml")
CODES = {signal.SIGINT: 130, signal.SIGTERM: 143, signal.SIGHUP: 129}
SIGNALS = list(CODES)


def _python(
    code: str, *, env: dict | None = None, timeout: float = 60
) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=ROOT,
        env={**os.environ, **(env or {})},
    )


def _entry(argv: list[str], before: str = "") -> str:
    """Code that runs ``hybrid-opt argv`` through the console script's entry point, after
    ``before`` (a hook planted in the child)."""
    return (
        "import os, signal, sys\n"
        f"{before}\n"
        f"sys.argv = ['hybrid-opt', *{argv!r}]\n"
        "from hybrid_opt.__main__ import console\n"
        "console()\n"
    )


def _clean(err: str) -> None:
    assert "Traceback" not in err and "Exception ignored" not in err, err


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def _gone(procs: list[psutil.Process], within_s: float) -> list[int]:
    """The pids of ``procs`` still running (zombies count as gone) after ``within_s``."""
    deadline = time.monotonic() + within_s
    while True:
        alive = []
        for p in procs:
            try:
                if p.is_running() and p.status() != psutil.STATUS_ZOMBIE:
                    alive.append(p.pid)
            except psutil.NoSuchProcess:
                pass
        if not alive or time.monotonic() > deadline:
            return alive
        time.sleep(0.05)


# --- start-up: before main's handlers ---------------------------------------------------------


def test_the_console_script_is_the_entry_module():
    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    assert scripts["hybrid-opt"] == "hybrid_opt.__main__:console"


@pytest.mark.parametrize("sig", SIGNALS, ids=lambda s: s.name)
def test_a_signal_during_the_imports_ends_the_command_with_its_code(sig):
    """The signal arrives while the command line's modules are imported (a hook on the
    import of hybrid_opt.outputs sends it): one line, 128 + n, no traceback."""
    hook = (
        "class Hook:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name == 'hybrid_opt.outputs':\n"
        f"            os.kill(os.getpid(), {int(sig)})\n"
        "        return None\n"
        "sys.meta_path.insert(0, Hook())\n"
    )
    done = _python(_entry(["check", PAPER], hook))
    assert done.returncode == CODES[sig], done.stderr
    assert done.stderr == f"hybrid-opt: interrupted by {sig.name}: stopped\n"
    assert done.stdout == ""


def _interpreter_start(err: str) -> bool:
    """A KeyboardInterrupt raised before the entry module's first line: while the interpreter
    was still starting (runpy finding the module to run, site's import hooks) or loading the
    package's door (``hybrid_opt/__init__.py``, which Python imports before the entry module
    and which runs no handler of its own): no frame of the project but that door."""
    frames = [ln.strip() for ln in err.splitlines() if ln.strip().startswith("File ")]
    ours = [f for f in frames if "hybrid_opt" in f and "hybrid_opt/__init__.py" not in f]
    return err.rstrip().endswith("KeyboardInterrupt") and bool(frames) and not ours


@pytest.mark.slow
def test_sigint_anywhere_in_the_start_up_never_prints_a_traceback():
    """SIGINT after delays spread over a whole `check` (about 0.5 s). Only the interpreter's
    own start, before the first line of the project (its site module), may still end by the
    signal itself (-2, which a shell reports as 130) or by Python's "Fatal Python error"."""
    cmd = [sys.executable, "-m", "hybrid_opt", "check", PAPER]
    codes = []
    for k in range(24):
        p = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        time.sleep(0.3 * k / 23)
        if p.poll() is not None:  # done before the signal (a fast machine): nothing to see
            p.communicate()
            continue
        p.send_signal(signal.SIGINT)
        err = p.communicate(timeout=60)[1].decode()
        codes.append(p.returncode)
        if "Fatal Python error" in err:  # the interpreter's start (site), not ours
            assert p.returncode == 1 and "hybrid_opt/" not in err, err
            continue
        if _interpreter_start(err):  # the interpreter still starting: not ours either
            continue
        _clean(err)
        assert p.returncode in (130, -signal.SIGINT), err
    assert len(codes) >= 12, codes  # most signals landed before the end (else nothing is tested)
    assert codes.count(130) >= len(codes) // 2, codes


# --- during and after a run ------------------------------------------------------------------


def test_a_signal_whose_exception_was_swallowed_still_stops_the_command(monkeypatch, capsys):
    """The handler's exception raised inside a weakref callback (where Python prints
    "Exception ignored" and goes on): the command still exits 130, quietly."""
    import hybrid_opt.cli as cli

    class Thing:
        pass

    def landed(ref):
        os.kill(os.getpid(), signal.SIGINT)
        for _ in range(10_000):  # the handler runs here, in the callback
            pass

    def check(args):
        thing = Thing()
        keep = weakref.ref(thing, landed)
        del thing
        assert keep() is None
        return 0

    monkeypatch.setattr(cli, "cmd_check", check)
    assert main(["check", PAPER]) == 130
    err = capsys.readouterr().err
    assert err.strip().splitlines() == [
        "hybrid-opt: interrupted by SIGINT (the run had gone on to its end): stopped"
    ]


def test_a_signal_after_the_run_still_gives_its_code():
    """SIGTERM from an exit handler, once `check` has printed everything: 143, the output
    still flushed, one line on stderr."""
    hook = "import atexit\natexit.register(lambda: os.kill(os.getpid(), signal.SIGTERM))\n"
    done = _python(_entry(["check", PAPER], hook))
    assert done.returncode == 143, done.stderr
    assert "paper-example" in done.stdout and "proven singularity-free" in done.stdout
    assert done.stderr == "hybrid-opt: interrupted by SIGTERM: stopped\n"


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGHUP], ids=lambda s: s.name)
def test_a_signal_while_a_solve_writes_its_outputs_keeps_the_earlier_ones(tmp_path, sig):
    """The signal at the last stage of a solve (its outputs being written): 128 + n, the
    earlier run's files as they were, no staging left."""
    out = tmp_path / "o"
    args = ["solve", PAPER, "--out", str(out), "--method", "nominal", "--no-plots"]
    assert _python(_entry(args)).returncode == 3
    before = _snapshot(out)
    hook = (
        "import hybrid_opt.runs._pipeline as pipeline\n"
        "write = pipeline._write_into\n"
        "def late(*a, **k):\n"
        f"    os.kill(os.getpid(), {int(sig)})\n"
        "    return write(*a, **k)\n"
        "pipeline._write_into = late\n"
    )
    done = _python(_entry(args, hook))
    assert done.returncode == CODES[sig], done.stderr
    _clean(done.stderr)
    assert f"interrupted by {sig.name}" in done.stderr
    assert _snapshot(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o"]


def _quick_problems(folder: Path, n: int) -> list[str]:
    """``n`` problems that plan in well under a second (nominal, certified)."""
    out = []
    for k in range(n):
        data = {"name": f"q{k}", "robot": ROBOT, "start": [0] * 6, "goal": [5, 5, 5 + k, 0, 0, 0]}
        f = folder / f"q{k}.yaml"
        f.write_text(yaml.safe_dump(data))
        out.append(str(f))
    return out


@pytest.mark.slow
@pytest.mark.parametrize(
    "sig,group",
    [(signal.SIGTERM, False), (signal.SIGINT, True), (signal.SIGHUP, True)],
    ids=["SIGTERM", "Ctrl-C to the group", "SIGHUP to the group"],
)
def test_a_signal_late_in_a_batch_keeps_the_finished_rows(tmp_path, sig, group):
    """The signal once the first of three problems is written (its progress line read from
    stderr), to the batch or to its whole process group (workers too): 128 + n, no
    traceback from any process, the finished problem's rows kept, no worker left."""
    files = _quick_problems(tmp_path, 3)
    out = tmp_path / "b"
    cmd = [sys.executable, "-m", "hybrid_opt", "batch", *files, "--out", str(out)]
    cmd += ["--workers", "1", "--method", "nominal", "--no-plots", "--no-timing"]
    p = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, start_new_session=True)  # fmt: skip
    watchdog = threading.Timer(60, lambda: os.killpg(p.pid, signal.SIGKILL))
    watchdog.start()
    try:
        err = []
        for line in p.stderr:
            err.append(line)
            if line.startswith("[1/3]"):
                break
        family = psutil.Process(p.pid).children(recursive=True)
        (os.killpg if group else os.kill)(p.pid, sig)
        err.append(p.stderr.read())
        p.wait()
    finally:
        watchdog.cancel()
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    err = "".join(err)
    assert p.returncode == CODES[sig], err
    _clean(err)
    assert f"interrupted by {sig.name}" in err
    rows = (out / "results.csv").read_text().splitlines()
    assert rows[0].startswith("name,") and len(rows) >= 2
    assert json.loads((out / "summary.json").read_text())["batch"]["problems"] == 3
    assert _gone(family, 5.0) == []


@pytest.mark.slow
def test_sigterm_while_the_cluster_starts_stops_cleanly(tmp_path):
    """SIGTERM as a worker of the batch's cluster starts (a hook on Dask's Nanny): the start
    is not cut (Dask's exit handler would fail on a half-started cluster with an
    AssertionError), the batch stops with 143 and leaves no process behind."""
    token = uuid.uuid4().hex
    hook = (
        "from distributed.nanny import Nanny\n"
        "start = Nanny.start_unsafe\n"
        "async def early(self):\n"
        "    os.kill(os.getpid(), signal.SIGTERM)\n"
        "    return await start(self)\n"
        "Nanny.start_unsafe = early\n"
    )
    files = _quick_problems(tmp_path, 1)
    args = ["batch", *files, "--out", str(tmp_path / "b"), "--workers", "1"]
    done = _python(_entry([*args, "--method", "nominal"], hook), env={"HO_TEST": token})
    assert done.returncode == 143, done.stderr
    _clean(done.stderr)
    assert "AssertionError" not in done.stderr
    assert done.stderr.strip().endswith("interrupted by SIGTERM: stopped; the earlier outputs "
                                        "are as they were")  # fmt: skip
    left = []
    for proc in psutil.process_iter(["pid"]):
        try:
            if proc.environ().get("HO_TEST") == token:
                left.append(proc)
        except (psutil.AccessDenied, psutil.NoSuchProcess, psutil.ZombieProcess):
            pass
    assert _gone(left, 5.0) == []


# --- worker pools die with their parent ------------------------------------------------------


@pytest.mark.slow
def test_a_workspace_pool_dies_with_its_parent_killed_by_sigkill(tmp_path):
    cmd = [sys.executable, "-m", "hybrid_opt", "workspace", ROBOT, "--out", str(tmp_path / "m")]
    cmd += ["--grid", "x=-60:60:60", "y=-60:60:60", "z=0:100:50", "--no-plots", "--workers", "2"]
    p = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        parent = psutil.Process(p.pid)
        deadline = time.monotonic() + 30
        workers: list[psutil.Process] = []
        while time.monotonic() < deadline:  # both workers at work
            workers = [c for c in parent.children() if "spawn_main" in " ".join(c.cmdline())]
            if len(workers) == 2 and all(w.cpu_times().user > 0.3 for w in workers):
                break
            time.sleep(0.05)
        assert len(workers) == 2 and p.poll() is None
        os.kill(p.pid, signal.SIGKILL)
        p.wait(timeout=10)
        assert _gone(workers, 3.0) == []
    finally:
        if p.poll() is None:
            p.kill()


def test_a_pool_worker_without_the_kernels_request_sees_its_parent_go():
    """Where ``PR_SET_PDEATHSIG`` is missing, a pool worker polls its parent: the fallback,
    run alone in a forked child whose parent is then killed."""
    code = (
        "import os, time\n"
        "from hybrid_opt._runtime import forked\n"
        "forked.PARENT_POLL_S = 0.05\n"
        "me = os.getpid()\n"
        "child = os.fork()\n"
        "if child == 0:\n"
        "    forked._watch_parent(me)\n"
        "print(child, flush=True)\n"
        "time.sleep(60)\n"
    )
    p = subprocess.Popen([sys.executable, "-c", code], cwd=ROOT, stdout=subprocess.PIPE, text=True)
    try:
        child = psutil.Process(int(p.stdout.readline()))
        time.sleep(0.2)
        assert _gone([child], 0.0) == [child.pid]  # alive while its parent is
        p.kill()
        p.wait(timeout=10)
        assert _gone([child], 2.0) == []
    finally:
        if p.poll() is None:
            p.kill()


# --- the standard streams ---------------------------------------------------------------------


@pytest.mark.parametrize("closed", [">&-", "2>&-", ">&- 2>&-", "<&-"])
def test_closed_standard_streams_end_cleanly(closed):
    cmd = f"{sys.executable} -m hybrid_opt check {PAPER} {closed}"
    done = subprocess.run(["bash", "-c", cmd], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    _clean(done.stderr)
    assert done.stderr == ""


def test_closed_stdout_still_reports_a_bad_file(tmp_path):
    cmd = f"{sys.executable} -m hybrid_opt check {tmp_path / 'none.yaml'} >&-"
    done = subprocess.run(["bash", "-c", cmd], capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1 and "not found" in done.stderr


def test_an_ascii_terminal_prints_a_unicode_name_escaped(tmp_path):
    data = yaml.safe_load((PROBLEMS / "paper.yaml").read_text())
    f = tmp_path / "größe.yaml"
    f.write_text(
        yaml.safe_dump({**data, "name": "Größe ✓ 試験", "robot": ROBOT}, allow_unicode=True)
    )
    env = {"PYTHONIOENCODING": "ascii"}
    done = _python(_entry(["check", str(f)]), env=env)
    assert done.returncode == 0, done.stderr
    assert done.stderr == ""
    assert "problem Gr\\xf6\\xdfe \\u2713 \\u8a66\\u9a13" in done.stdout
    missing = _python(_entry(["check", str(tmp_path / "größe-none.yaml")]), env=env)
    assert missing.returncode == 2
    assert "gr\\xf6\\xdfe-none.yaml" in missing.stderr and "Traceback" not in missing.stderr


# --- workers beyond the processors -----------------------------------------------------------


def test_a_cluster_has_at_most_one_worker_per_processor():
    cores = forked.processors()
    assert cluster_workers(64) == cores
    assert cluster_workers(1) == 1
    assert cluster_workers(cores) == cores


@pytest.mark.slow
def test_sixty_four_workers_on_a_small_machine_are_capped(tmp_path):
    files = _quick_problems(tmp_path, 1)
    args = ["batch", *files, "--out", str(tmp_path / "b"), "--workers", "64"]
    done = _python(_entry([*args, "--method", "nominal", "--no-plots"]), timeout=120)
    assert done.returncode == 0, done.stderr
    _clean(done.stderr)
    cores = forked.processors()
    if cores < 64:
        assert f"hybrid-opt: --workers 64: {cores} used (one per processor)" in done.stderr
    assert f"on {min(cores, 64)} worker(s)" in done.stdout
