"""Hostile input and interrupted runs: nothing written outside its folder, nothing lost, no
hang. Each case is bounded in time (an alarm) and in memory (the growth of the peak RSS)."""

from __future__ import annotations

import copy
import json
import os
import resource
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import hybrid_opt as ho
from conftest import PROBLEMS
from hybrid_opt.cli import main
from hybrid_opt.errors import Interrupted
from hybrid_opt.outputs import _staging as staging

ROBOT = str(PROBLEMS / "robots" / "default.yaml")
BASE = {"robot": ROBOT, "start": [0, 0, 0, 0, 0, 0], "goal": [5, 5, 5, 0, 0, 0]}
MB = 1024  # ru_maxrss is in KiB on Linux


@pytest.fixture
def bounded():
    """Fail a case that runs over 30 s or grows the process's peak memory by over 400 MB."""

    def alarm(signum, frame):
        raise TimeoutError("the case ran over 30 s")

    old = signal.signal(signal.SIGALRM, alarm)
    signal.alarm(30)
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    yield
    signal.alarm(0)
    signal.signal(signal.SIGALRM, old)
    grown = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before
    assert grown < 400 * MB, f"peak memory grew by {grown / MB:.0f} MB"


def _file(tmp_path: Path, data, name: str = "p.yaml") -> Path:
    f = tmp_path / name
    if isinstance(data, bytes):
        f.write_bytes(data)
    else:
        f.write_text(data if isinstance(data, str) else yaml.safe_dump(data))
    return f


def _with(**changes) -> dict:
    data = copy.deepcopy(BASE)
    for key, value in changes.items():
        node = data
        parts = key.split("__")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = value
    return data


def _one_line_error(capsys, rc: int, expected_rc: int = 2, words: str = "") -> str:
    err = capsys.readouterr().err.strip()
    assert rc == expected_rc, err
    assert err.count("\n") == 0 and len(err) < 600, err
    assert "Traceback" not in err and words in err, err
    return err


# --- 1. the problem's name cannot put outputs anywhere else ----------------------------------


@pytest.mark.parametrize(
    "name,folder",
    [
        ("/abs/path", "abs_path"),
        ("../../../somewhere", "somewhere"),
        ("..", "problem"),
        (".", "problem"),
        ("a/../../b", "a_.._.._b"),
        ("C:\\temp\\x", "C_temp_x"),
    ],
)
def test_name_cannot_escape_out(tmp_path, monkeypatch, bounded, name, folder):
    work = tmp_path / "work"
    work.mkdir()
    f = _file(tmp_path, _with(name=name))
    monkeypatch.chdir(work)
    rc = main(["solve", str(f), "--method", "nominal", "--no-plots", "--no-timing"])
    assert rc == 0
    assert [p.name for p in work.iterdir()] == ["out"]
    assert [p.name for p in (work / "out").iterdir()] == [folder]
    summary = json.loads((work / "out" / folder / "summary.json").read_text())
    assert summary["problem"] == name  # the name itself is kept, only the folder is a slug
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.yaml", "work"]


# --- 2. and 7. signals: exit 130 / 143 / 129, earlier outputs kept, no staging ---------------


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


@pytest.mark.slow
@pytest.mark.parametrize("sig,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_during_ipopt_stops_and_keeps_earlier_outputs(tmp_path, sig, code):
    paper = yaml.safe_load((PROBLEMS / "paper.yaml").read_text())
    slow = _file(tmp_path, {**paper, "name": "slow", "robot": ROBOT, "samples": 2001})
    out = tmp_path / "o"
    cmd = [sys.executable, "-m", "hybrid_opt.cli", "solve", str(slow), "--out", str(out)]
    done = subprocess.run([*cmd, "--method", "nominal", "--no-plots"], capture_output=True)
    assert done.returncode == 3
    before = _snapshot(out)
    proc = subprocess.Popen([*cmd, "--method", "optimal"], stderr=subprocess.PIPE, text=True)
    time.sleep(3.0)  # imports ~1 s, then IPOPT on 2001 samples (~6 s)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == code, err
    assert f"interrupted by {signal.Signals(sig).name}" in err
    assert "certified" not in err
    assert _snapshot(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o", "p.yaml"]  # no staging left


def test_interrupt_while_writing_keeps_earlier_outputs(tmp_path, monkeypatch, capsys, bounded):
    out = tmp_path / "o"
    nominal = str(PROBLEMS / "nominal_ok.yaml")
    assert main(["solve", nominal, "--method", "nominal", "--out", str(out), "--no-plots"]) == 0
    before = _snapshot(out)
    import hybrid_opt.outputs

    def killed(*args, **kwargs):
        raise Interrupted(signal.SIGTERM)

    monkeypatch.setattr(hybrid_opt.outputs, "plot_results", killed)
    rc = main(["solve", nominal, "--method", "greedy", "--out", str(out)])
    assert rc == 143
    assert "interrupted by SIGTERM" in capsys.readouterr().err
    assert _snapshot(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o"]


def test_solver_stopped_by_a_signal_is_never_a_result(paper, bounded):
    """SIGINT inside IPOPT comes back as an interrupt (CasADi itself only returns
    NonIpopt_Exception_Thrown), never as a path, certified or not."""
    # the fast objective keeps every one of the 801 samples: seconds of IPOPT
    problem = paper.replace(samples=801)
    timer = threading.Timer(1.5, os.kill, (os.getpid(), signal.SIGINT))
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            ho.plan_optimal(problem, objective="fast")
    finally:
        timer.cancel()


# --- 3. and 4. files that are not problems ---------------------------------------------------

NOT_PROBLEMS = [
    (
        "alias bomb",
        "a: &a [x,x,x,x,x,x,x,x,x]\nb: &b [*a,*a,*a,*a,*a,*a,*a,*a,*a]\n"
        "c: &c [*b,*b,*b,*b,*b,*b,*b,*b,*b]\nd: [*c,*c,*c,*c,*c,*c,*c,*c,*c]\n",
        "anchors",
    ),
    ("latin-1", "name: Bahn \xfcber\n".encode("latin-1"), "not UTF-8"),
    ("utf-16", "name: x\n".encode("utf-16"), "UTF-16"),
    ("garbage", bytes(range(256)) * 4, "not UTF-8"),
    ("deep nesting", "a: " + "[" * 1000 + "]" * 1000 + "\n", "nested too deeply"),
    ("duplicate key", "name: a\nname: b\n", "duplicate key"),
    ("python tag", "!!python/object/apply:os.system ['true']\n", "unsupported YAML tag"),
]


@pytest.mark.parametrize("case,content,words", NOT_PROBLEMS, ids=[c[0] for c in NOT_PROBLEMS])
def test_files_that_are_not_problems(tmp_path, capsys, bounded, case, content, words):
    f = _file(tmp_path, content)
    out = tmp_path / "out"
    for command in (["check", str(f)], ["solve", str(f), "--out", str(out)]):
        _one_line_error(capsys, main(command), 2, words)
    assert not out.exists()


def test_a_big_file_is_refused_by_its_size(tmp_path, capsys, bounded):
    f = tmp_path / "big.yaml"
    with f.open("wb") as fh:
        fh.truncate(50 * 2**20)  # sparse: 50 MB of zeros, not written
    t0 = time.perf_counter()
    _one_line_error(capsys, main(["check", str(f)]), 2, "file too large")
    assert time.perf_counter() - t0 < 1.0


def test_dev_zero_is_refused(capsys, bounded):
    _one_line_error(capsys, main(["check", "/dev/zero"]), 2, "not a regular file")


BAD_VALUES = [
    ("long name", _with(name="x" * 5000), "name"),
    ("NUL in name", _with(name="a\x00b"), "control characters"),
    ("newline in name", _with(name="a\nb"), "control characters"),
    ("long robot path", _with(robot="r" * 5000), "robot"),
    ("huge detour grid", _with(detour__max_offset=1000, detour__step=0.001), "detour.step"),
    ("overflowing detour", _with(detour__max_offset=1e300, detour__step=1e-300), "detour"),
    ("offset too large", _with(detour__max_offset=1e6), "detour.max_offset"),
    ("control rate", _with(timing__rate_hz=1_000_000), "timing.rate_hz"),
    ("samples", _with(samples=20_000), "samples"),
    ("pose of 1e308", _with(goal=[1e308, 0, 0, 0, 0, 0]), "goal"),
    ("degrees for radians", _with(goal=[0, 0, 0, 0, 0, 90]), "goal"),
    ("delta bounds beyond [0, 1]", _with(delta_bounds=[-1, 2]), "delta_bounds"),
]


@pytest.mark.parametrize("case,data,words", BAD_VALUES, ids=[c[0] for c in BAD_VALUES])
def test_valid_looking_values_beyond_the_limits(tmp_path, capsys, bounded, case, data, words):
    f = _file(tmp_path, data)
    out = tmp_path / "out"
    _one_line_error(capsys, main(["solve", str(f), "--out", str(out)]), 2, words)
    assert not out.exists()


def test_a_tiny_v_max_is_refused_before_timing(tmp_path, capsys, bounded):
    """v_max 0.003 mm/s (a plausible unit mistake): the certified path is written, and the
    profile is refused at once with its estimated size, not computed for minutes."""
    f = _file(tmp_path, _with(timing__v_max=0.003))
    out = tmp_path / "o"
    t0 = time.perf_counter()
    rc = main(["solve", str(f), "--method", "nominal", "--out", str(out), "--no-plots"])
    assert rc == 4 and time.perf_counter() - t0 < 10  # certified, not timed
    s = json.loads((out / "summary.json").read_text())["results"]["nominal"]
    assert s["duration_s"] is None
    assert "rows" in s["timing"] and "over the limit of 50,000" in s["timing"]
    assert "check the units of v_max" in capsys.readouterr().out


def test_long_out_is_a_clean_error(tmp_path, capsys, bounded):
    out = tmp_path / ("o" * 300)
    f = str(PROBLEMS / "nominal_ok.yaml")
    _one_line_error(capsys, main(["solve", f, "--method", "nominal", "--out", str(out)]), 2)


def test_closed_pipe_ends_quietly(bounded):
    cmd = f"{sys.executable} -m hybrid_opt.cli check {PROBLEMS / 'paper.yaml'} | head -c 10"
    done = subprocess.run(["bash", "-c", f"set -o pipefail; {cmd}"], capture_output=True, text=True)
    assert done.stdout == "problem pa"
    assert done.stderr == "", done.stderr
    assert done.returncode == 141  # 128 + SIGPIPE, as a shell reports a closed pipe


# --- 6. and 7. staging on the target's file system, atomic switch, lock -----------------------


def _fill(files: dict[str, str]):
    def fill(folder: Path) -> None:
        for name, text in files.items():
            (folder / name).write_text(text)

    return fill


def test_switch_keeps_other_files_and_replaces_written_ones(tmp_path, bounded):
    out = tmp_path / "o"
    staging.write_staged(out, _fill({"summary.json": "1", "a.csv": "old"}))
    (out / "note.txt").write_text("mine")
    staging.write_staged(out, _fill({"summary.json": "2"}))
    assert _snapshot(out) == {"a.csv": b"old", "note.txt": b"mine", "summary.json": b"2"}
    assert oct(out.stat().st_mode & 0o777) == oct(0o777 & ~_umask())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o"]  # no lock, no staging left


@pytest.mark.parametrize("inside", [False, True], ids=["sibling", "inside"])
def test_an_earlier_runs_plan_files_do_not_outlive_it(tmp_path, monkeypatch, bounded, inside):
    """A run that certifies optimal, then one that does not: the first run's
    optimal_path.csv and optimal_profile.csv must not stay beside the second's
    optimal_path_uncertified.csv (a script globbing *_path.csv would take them for the
    plan); the user's own files stay."""
    from hybrid_opt.outputs import is_plan_file

    out = tmp_path / "o"
    out.mkdir()
    if inside:
        monkeypatch.setattr(staging, "_is_mount_point", lambda folder: True)
    first = {"summary.json": "1", "optimal_path.csv": "p", "optimal_profile.csv": "q"}
    staging.write_staged(out, _fill(first), replaces=is_plan_file)
    (out / "note.txt").write_text("mine")
    second = {"summary.json": "2", "optimal_path_uncertified.csv": "u"}
    staging.write_staged(out, _fill(second), replaces=is_plan_file)
    assert _snapshot(out) == {
        "note.txt": b"mine",
        "optimal_path_uncertified.csv": b"u",
        "summary.json": b"2",
    }


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def test_on_a_mount_point_staging_is_inside(tmp_path, monkeypatch, bounded):
    """--out on another file system than its parent (a Docker volume, a tmpfs): the staging
    folder lives inside it, so the moves never cross file systems."""
    out = tmp_path / "vol"
    out.mkdir()
    (out / "summary.json").write_text("old")
    monkeypatch.setattr(staging, "_is_mount_point", lambda folder: True)
    seen = []

    def fill(folder: Path) -> None:
        seen.append(folder.parent)
        (folder / "summary.json").write_text("new")

    staging.write_staged(out, fill)
    assert seen == [out]
    assert _snapshot(out) == {"summary.json": b"new"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["vol"]


def test_a_kill_mid_switch_is_repaired_by_the_next_run(tmp_path, monkeypatch, bounded):
    """SIGKILL between the two renames of the fallback switch leaves no --out, a complete
    staging folder and the earlier run aside: the next write rolls forward first."""
    out = tmp_path / "o"
    complete = tmp_path / ".o.staging-dead"
    complete.mkdir()
    (complete / "summary.json").write_text("new")
    (complete / staging.MARKER).touch()
    aside = tmp_path / ".o.old-dead" / "run"
    aside.mkdir(parents=True)
    (aside / "summary.json").write_text("old")
    (aside / "keep.txt").write_text("old only")
    staging._recover_sibling(out)
    assert _snapshot(out) == {"summary.json": b"new"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o"]
    # a staging folder a kill left incomplete is dropped; an earlier run aside comes back
    out.rename(tmp_path / ".o.old-x")
    (tmp_path / ".o.old-x").rename(tmp_path / "tmp")
    (tmp_path / ".o.old-x").mkdir()
    (tmp_path / "tmp").rename(tmp_path / ".o.old-x" / "run")
    (tmp_path / ".o.staging-half").mkdir()
    staging._recover_sibling(out)
    assert _snapshot(out) == {"summary.json": b"new"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o"]


def test_a_kill_mid_switch_inside_a_mount_point_is_completed(tmp_path, bounded):
    out = tmp_path / "vol"
    half = out / ".staging-dead"
    half.mkdir(parents=True)
    (out / "summary.json").write_text("new")  # moved before the kill
    (out / "a.csv").write_text("old")
    (half / "a.csv").write_text("new")  # not yet moved
    (out / staging.JOURNAL).write_text(
        json.dumps({"staging": half.name, "files": ["a.csv", "summary.json"]})
    )
    staging._recover_inside(out)
    assert _snapshot(out) == {"a.csv": b"new", "summary.json": b"new"}


def test_two_runs_on_one_folder_do_not_interleave(tmp_path, bounded):
    out = tmp_path / "o"
    started, release = threading.Event(), threading.Event()

    def slow_fill(folder: Path) -> None:
        started.set()
        release.wait(10)
        (folder / "summary.json").write_text("first")

    first = threading.Thread(target=staging.write_staged, args=(out, slow_fill))
    first.start()
    started.wait(10)
    with pytest.raises(ho.InputError, match="another hybrid-opt run is writing this folder"):
        staging.write_staged(out, _fill({"summary.json": "second"}), wait_s=0.3)
    waiting = threading.Thread(
        target=staging.write_staged, args=(out, _fill({"summary.json": "second"}))
    )
    waiting.start()
    time.sleep(0.2)
    release.set()
    first.join(10)
    waiting.join(10)
    assert (out / "summary.json").read_text() == "second"  # one whole run after the other


# --- 8. the API validates what it is given ---------------------------------------------------


def test_api_problems_are_validated(paper, bounded):
    cases = [
        ({"delta_bounds": (0.8, 0.2)}, "delta_bounds"),
        ({"detour": {"max_offset": -1.0}}, "detour.max_offset"),
        ({"detour": {"max_offset": float("nan")}}, "detour.max_offset"),
        ({"detour": {"step": 0.0}}, "detour.step"),
        ({"timing": {"rate_hz": 0.0}}, "timing.rate_hz"),
        ({"timing": {"v_max": [1.0, 2.0]}}, "timing.v_max"),
        ({"margins": {"det_hex_ratio": float("nan")}}, "margins.det_hex_ratio"),
        ({"goal": np.array([1.0, 2.0])}, "goal"),
        ({"samples": 2.5}, "samples"),
    ]
    for change, field in cases:
        with pytest.raises(ho.ProblemFileError) as info:
            paper.replace(**change)
        assert info.value.field == field, (change, str(info.value))
    # model_copy(update=...) skips pydantic's validation; the problem does not
    sneaky = paper.margins.model_copy(update={"stroke": -5.0})
    with pytest.raises(ho.ProblemFileError, match=r"margins\.stroke"):
        paper.replace(margins=sneaky)
    with pytest.raises(ho.ProblemFileError, match="unknown field 'max_offset'"):
        paper.replace(max_offset=5.0)
    with pytest.raises(ho.ProblemFileError, match="robot"):
        ho.Problem(**{**_fields(paper), "robot": "default.yaml"})
    with pytest.raises(ho.ProblemFileError, match="start"):
        ho.Problem(**{**_fields(paper), "start": [0, 0, float("inf"), 0, 0, 0]})


def _fields(problem: ho.Problem) -> dict:
    import dataclasses

    return {f.name: getattr(problem, f.name) for f in dataclasses.fields(problem) if f.init}


def test_robot_methods_refuse_what_numpy_would_coerce(robot, bounded):
    home = np.zeros((1, 6))
    for bad, words in (
        ((home + 0j, 0.5), "real numbers"),
        ((home, "0.5"), "real numbers"),
        ((home, 1.5), r"\[0, 1\]"),
        ((home, -0.1), r"\[0, 1\]"),
        ((np.zeros((1, 5)), 0.5), "shape"),
    ):
        with pytest.raises(ho.InputError, match=words):
            robot.leg_lengths(*bad)


def test_timing_keywords_are_validated(paper, bounded):
    res = ho.nominal_path(paper)
    for kwargs, words in (
        ({"v_max": [1.0, 2.0]}, "v_max"),
        ({"a_max": -1.0}, "a_max"),
        ({"grid_points": 1}, "grid_points"),
        ({"grid_points": 10**7}, "grid_points"),
    ):
        with pytest.raises(ho.InputError, match=words):
            ho.time_optimal_profile(paper, res, **kwargs)


# --- 9. smaller ones -----------------------------------------------------------------------


def test_yaml_1_2_numbers(tmp_path, bounded):
    text = yaml.safe_dump(BASE) + "margins: {stroke: 1e-1, det_hex_ratio: 5E-2}\n"
    p = ho.load_problem(_file(tmp_path, text))
    assert p.margins.stroke == 0.1 and p.margins.det_hex_ratio == 0.05


def test_robot_path_that_is_not_a_file_says_what_it_is(tmp_path, capsys, bounded):
    (tmp_path / "adir").mkdir()
    os.mkfifo(tmp_path / "fifo")
    (tmp_path / "loop").symlink_to(tmp_path / "loop")
    for target, words in (
        ("adir", "is a directory"),
        ("fifo", "not a regular file"),
        ("loop", "symlink loop"),
        ("/dev/zero", "not a regular file"),
    ):
        f = _file(tmp_path, _with(robot=target))
        _one_line_error(capsys, main(["check", str(f)]), 2, words)


def test_a_symlinked_problem_finds_its_robot_beside_the_real_file(tmp_path, bounded):
    real = tmp_path / "real"
    real.mkdir()
    (real / "bot.yaml").write_text((PROBLEMS / "robots" / "default.yaml").read_text())
    _file(real, _with(robot="bot.yaml"))
    elsewhere = tmp_path / "links"
    elsewhere.mkdir()
    (elsewhere / "p.yaml").symlink_to(real / "p.yaml")
    assert ho.load_problem(elsewhere / "p.yaml").robot.name == "default"


def test_version_and_command_usage(capsys, bounded):
    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert (
        info.value.code == 0 and capsys.readouterr().out.strip() == f"hybrid-opt {ho.__version__}"
    )
    with pytest.raises(SystemExit) as info:
        main(["solve", str(PROBLEMS / "paper.yaml"), "--bogus"])
    err = capsys.readouterr().err
    assert info.value.code == 2 and "usage: hybrid-opt solve" in err and "--bogus" in err


def test_internal_error_is_one_line_unless_debug(tmp_path, monkeypatch, capsys, bounded):
    import hybrid_opt.runs

    def bug(*args, **kwargs):
        raise ZeroDivisionError("float division by zero")

    monkeypatch.setattr(hybrid_opt.runs, "run", bug)  # the command calls the stage's door
    f = str(PROBLEMS / "nominal_ok.yaml")
    err = _one_line_error(capsys, main(["solve", f, "--out", str(tmp_path / "o")]), 1)
    assert "internal error: ZeroDivisionError" in err and "--debug" in err
    assert main(["--debug", "solve", f, "--out", str(tmp_path / "o")]) == 1
    assert "Traceback" in capsys.readouterr().err


# --- fuzz: whole files of random bytes and random YAML ---------------------------------------

_scalars = (
    st.none()
    | st.booleans()
    | st.integers(-(10**9), 10**9)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=12)
)
_yaml_values = st.recursive(
    _scalars,
    lambda inner: st.lists(inner, max_size=6) | st.dictionaries(st.text(max_size=8), inner),
    max_leaves=20,
)
_keys = st.sampled_from([*BASE, "samples", "delta", "margins", "detour", "timing", "name"])


def _check_outcome(f: Path) -> None:
    try:
        problem = ho.load_problem(f)
    except ho.ProblemFileError as exc:
        text = str(exc)
        assert "\n" not in text and len(text) < 1000, text
    else:
        assert problem.samples <= ho.problem.LIMITS["samples"]


@settings(
    max_examples=120, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck)
)
@given(st.binary(max_size=400))
def test_fuzz_random_bytes(tmp_path_factory, data):
    f = tmp_path_factory.mktemp("fuzz") / "p.yaml"
    f.write_bytes(data)
    _check_outcome(f)


@settings(
    max_examples=120, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck)
)
@given(st.dictionaries(_keys, _yaml_values, max_size=6))
def test_fuzz_random_yaml(tmp_path_factory, changes):
    f = tmp_path_factory.mktemp("fuzz") / "p.yaml"
    f.write_text(yaml.safe_dump({**BASE, **changes}, allow_unicode=True))
    _check_outcome(f)


# --- found by review -------------------------------------------------------------------------


def test_out_that_is_the_working_folder_is_not_swapped_away(tmp_path, monkeypatch, bounded):
    """--out . must not replace the caller's working folder (its inode stays, the shell is
    not left in a deleted folder): such a folder is written inside, file by file."""
    work = tmp_path / "w"
    work.mkdir()
    (work / "mine.txt").write_text("keep")
    inode = work.stat().st_ino
    monkeypatch.chdir(work)
    nominal = str(PROBLEMS / "nominal_ok.yaml")
    assert main(["solve", nominal, "--method", "nominal", "--out", ".", "--no-plots"]) == 0
    assert work.stat().st_ino == inode and os.getcwd() == str(work)
    assert (work / "summary.json").is_file() and (work / "mine.txt").read_text() == "keep"
    assert not [p for p in work.iterdir() if p.name.startswith(".")]


def test_a_symlinked_out_writes_into_its_target(tmp_path, bounded):
    real = tmp_path / "real"
    real.mkdir()
    link = tmp_path / "lnk"
    link.symlink_to(real)
    staging.write_staged(link, _fill({"summary.json": "1"}))
    assert link.is_symlink() and (real / "summary.json").read_text() == "1"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["lnk", "real"]


def test_subfolders_of_an_earlier_run_are_kept(tmp_path, bounded):
    out = tmp_path / "o"
    staging.write_staged(out, _fill({"summary.json": "1"}))
    (out / "notes").mkdir()
    (out / "notes" / "n.txt").write_text("mine")
    staging.write_staged(out, _fill({"summary.json": "2"}))
    assert (out / "notes" / "n.txt").read_text() == "mine"
    assert (out / "summary.json").read_text() == "2"


def test_the_root_folder_is_refused(bounded):
    with pytest.raises(ho.InputError, match="root folder"):
        staging.write_staged("/", _fill({"summary.json": "1"}))


def test_a_hostile_journal_moves_nothing_out_of_the_folder(tmp_path, bounded):
    out = tmp_path / "vol"
    out.mkdir()
    (tmp_path / "victim").write_text("safe")
    (out / staging.JOURNAL).write_text(json.dumps({"staging": "../..", "files": ["../victim"]}))
    staging._recover_inside(out)
    assert (tmp_path / "victim").read_text() == "safe"
    assert not (out / staging.JOURNAL).exists()


def test_an_interrupt_does_not_stop_a_later_run(paper, bounded):
    """A signal received in one handled block is forgotten when the block ends: the next
    solve in the same process runs (it used to raise Interrupted at once)."""
    from hybrid_opt._runtime.interrupts import handle_signals

    with pytest.raises(Interrupted), handle_signals():
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(1)
    assert ho.plan_optimal(paper).certified


def test_a_name_with_dollars_is_drawn_as_text(tmp_path, bounded):
    f = _file(tmp_path, _with(name="$\\frac{a$"))
    rc = main(["solve", str(f), "--method", "nominal", "--out", str(tmp_path / "o")])
    assert rc == 0 and (tmp_path / "o" / "platforms.png").is_file()


def test_a_hand_built_robot_is_validated_and_frozen(paper, bounded):
    import dataclasses

    with pytest.raises(ho.InputError, match=r"Robot\.v_max"):
        dataclasses.replace(paper.robot, v_max=np.array([1.0, 2.0, 3.0]))
    with pytest.raises(ho.InputError, match="below leg_max"):
        dataclasses.replace(paper.robot, leg_max=paper.robot.leg_min - 1.0)
    with pytest.raises(ValueError, match="read-only"):
        paper.robot.leg_min[0] = np.nan
    with pytest.raises(ValueError, match="read-only"):
        paper.start[0] = 1.0


def test_a_newline_in_a_key_stays_on_one_line(tmp_path, capsys, bounded):
    f = _file(tmp_path, yaml.safe_dump({**BASE, "margins": {"a\nb": 1}}))
    _one_line_error(capsys, main(["check", str(f)]), 2, "unknown field")


def test_solver_and_greedy_work_are_bounded(paper, bounded):
    with pytest.raises(ho.ProblemFileError, match=r"optimal\.max_iter"):
        paper.replace(optimal={"max_iter": 10**12})
    with pytest.raises(ho.ProblemFileError, match="greedy detour trials"):
        paper.replace(samples=2001, detour={"max_offset": 1000, "step": 1})
