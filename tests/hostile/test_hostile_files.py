"""Hostile files and folders: symbolic links, journals and locks planted in ``--out``, two
batches at once, FIFOs and devices, oversized fields and names, a removed working folder,
the root folder, a file that is not YAML. Each user mistake is exit 2 with one line and
nothing written; nothing is ever written or removed outside ``--out``. Every case is
bounded in time (a hang fails after 30 s instead of blocking) and memory (``bounded``)."""

from __future__ import annotations

import json
import os
import threading
from pathlib import Path

import pytest
import yaml
from test_hostile import ROBOT, _one_line_error, bounded  # noqa: F401 (the fixture)

import hybrid_opt as ho
from conftest import PROBLEMS
from hybrid_opt.cli import main
from hybrid_opt.outputs import _staging as staging
from hybrid_opt.runs import run_batch
from hybrid_opt.runs._batch_csv import read_results

NOMINAL = str(PROBLEMS / "nominal_ok.yaml")
SOLVE = ["--method", "nominal", "--no-plots", "--no-timing"]
BATCH = ["--workers", "0", "--method", "nominal", "--no-plots", "--no-timing"]
pytestmark = pytest.mark.usefixtures("bounded")


def _tree(folder: Path) -> dict[str, bytes | str]:
    """Every entry under ``folder``: a file's bytes, a link's target, ``dir`` for a folder."""
    out: dict[str, bytes | str] = {}
    for p in sorted(folder.rglob("*")):
        key = str(p.relative_to(folder))
        if p.is_symlink():
            out[key] = "-> " + os.readlink(p)
        elif p.is_dir():
            out[key] = "dir"
        elif p.is_file():
            out[key] = p.read_bytes()
        else:
            out[key] = "special"
    return out


def _task(tmp_path: Path, csv_name: str, file: str = "task.yaml") -> Path:
    f = tmp_path / file
    f.write_text(yaml.safe_dump({"name": "t", "robot": ROBOT, "waypoints": {"csv": csv_name}}))
    return f


# --- staging and locks never follow a symbolic link out of --out ----------------------------


def test_a_journal_whose_staging_folder_is_a_link_moves_nothing_in(tmp_path):
    out, outside = tmp_path / "vol", tmp_path / "outside"
    out.mkdir()
    outside.mkdir()
    (outside / "victim").write_text("safe")
    (outside / staging.MARKER).touch()
    (out / ".staging-evil").symlink_to(outside)
    (out / staging.JOURNAL).write_text(
        json.dumps({"staging": ".staging-evil", "files": ["victim", staging.MARKER]})
    )
    staging._recover_inside(out)
    assert _tree(outside) == {staging.MARKER: b"", "victim": b"safe"}
    assert _tree(out) == {}  # the link and the journal dropped, nothing moved in
    # beside --out: a planted link as a complete staging folder or as an earlier run aside
    side = tmp_path / "side"
    side.mkdir()
    (outside / "run").mkdir()
    (outside / "run" / "summary.json").write_text("theirs")
    (side / ".o.staging-evil").symlink_to(outside)
    (side / ".o.old-evil").symlink_to(outside)
    staging._recover_sibling(side / "o")
    assert _tree(side) == {}
    assert _tree(outside) == {
        staging.MARKER: b"",
        "run": "dir",
        "run/summary.json": b"theirs",
        "victim": b"safe",
    }


MALFORMED_JOURNALS = [
    ("remove not a list", {"staging": ".staging-a", "files": [], "remove": 5}),
    ("remove a string", {"staging": ".staging-a", "files": [], "remove": "keep"}),
    ("remove with a path", {"staging": ".staging-a", "files": [], "remove": ["../victim"]}),
    ("files a mapping", {"staging": ".staging-a", "files": {"keep": 1}}),
    ("files with a number", {"staging": ".staging-a", "files": ["keep", 3]}),
    ("staging a number", {"staging": 7, "files": ["keep"]}),
    ("staging not ours", {"staging": "elsewhere", "files": ["keep"]}),
    ("a list", [".staging-a", ["keep"]]),
    ("deep nesting", "[" * 100_000 + "]" * 100_000),
    ("not JSON", "{staging: .staging-a"),
    ("not UTF-8", b"\xff\xfe{}"),
]


@pytest.mark.parametrize("case,journal", MALFORMED_JOURNALS, ids=[c[0] for c in MALFORMED_JOURNALS])
def test_a_malformed_journal_is_dropped_and_moves_nothing(tmp_path, case, journal):
    out = tmp_path / "vol"
    (out / ".staging-a").mkdir(parents=True)
    (out / ".staging-a" / "keep").write_text("staged")
    for name in ("keep", "k", "e", "p"):
        (out / name).write_text("mine")
    (tmp_path / "victim").write_text("safe")
    if isinstance(journal, bytes):
        (out / staging.JOURNAL).write_bytes(journal)
    else:
        text = journal if isinstance(journal, str) else json.dumps(journal)
        (out / staging.JOURNAL).write_text(text)
    staging._recover_inside(out)
    assert _tree(out) == {name: b"mine" for name in ("e", "k", "keep", "p")}
    assert (tmp_path / "victim").read_text() == "safe"


@pytest.mark.parametrize("kind", ["link to a file", "link to a FIFO", "FIFO"])
def test_a_journal_that_is_not_a_regular_file_is_not_read(tmp_path, kind):
    out = tmp_path / "vol"
    out.mkdir()
    target = tmp_path / "target"
    if kind == "link to a file":
        target.write_text(json.dumps({"staging": ".staging-a", "files": [], "remove": ["x"]}))
    else:
        os.mkfifo(target if kind != "FIFO" else out / staging.JOURNAL)
    if kind != "FIFO":
        (out / staging.JOURNAL).symlink_to(target)
    (out / "x").write_text("mine")
    staging._recover_inside(out)  # a FIFO read would block: the alarm fails the case
    assert _tree(out) == {"x": b"mine"}
    assert target.exists() or kind == "FIFO"


@pytest.mark.parametrize("mode", ["sibling", "inside", "batch"])
def test_a_planted_lock_link_is_refused_and_creates_nothing(tmp_path, monkeypatch, capsys, mode):
    work, outside = tmp_path / "work", tmp_path / "outside"
    (work / "o").mkdir(parents=True)
    outside.mkdir()
    (work / "o" / "mine.txt").write_text("keep")
    lock = {
        "sibling": work / ".o.lock",
        "inside": work / "o" / staging.LOCK_INSIDE,
        "batch": work / "o" / ".hybrid-opt-batch.flock",
    }[mode]
    lock.symlink_to(outside / "created")
    if mode == "inside":
        monkeypatch.setattr(staging, "_is_mount_point", lambda folder: True)
    before = _tree(work)
    args = ["solve", NOMINAL, *SOLVE] if mode != "batch" else ["batch", NOMINAL, *BATCH]
    rc = main([*args, "--out", str(work / "o")])
    _one_line_error(capsys, rc, 2, f"the lock file {lock.name} is a symbolic link")
    assert _tree(outside) == {}
    assert _tree(work) == before


# --- two batches at once into one --out: the second is refused, no row lost -----------------


def test_a_second_batch_into_a_running_batchs_folder_is_refused(tmp_path, capsys):
    inputs = []
    for name in ("one", "two", "three"):
        data = yaml.safe_load(Path(NOMINAL).read_text())
        f = tmp_path / f"{name}.yaml"
        f.write_text(yaml.safe_dump({**data, "name": name, "robot": ROBOT}))
        inputs.append(str(f))
    out = tmp_path / "b"
    first_done, release = threading.Event(), threading.Event()
    outcome: dict = {}

    def on_outcome(_):
        first_done.set()
        release.wait(20)  # the first batch holds its folder while the second tries

    def first():
        outcome["summary"] = run_batch(
            inputs, out, methods=["nominal"], timing=False, plots=False, workers=0,
            progress=False, on_outcome=on_outcome,
        )  # fmt: skip

    thread = threading.Thread(target=first)
    thread.start()
    try:
        assert first_done.wait(20)
        capsys.readouterr()  # the first batch's progress lines
        rc = main(["batch", *inputs[:1], "--out", str(out), "--resume", *BATCH])
        _one_line_error(capsys, rc, 2, "another batch is running into this folder")
    finally:
        release.set()
        thread.join(20)
    summary = outcome["summary"]
    assert summary.exit_code == 0 and summary.certified == 3
    rows = read_results(out / "results.csv")
    assert sorted(r["name"] for r in rows) == ["one", "three", "two"]
    assert not (out / ".hybrid-opt-batch.flock").exists()
    # once it is done, a resumed batch runs: the lock is free, every row kept
    assert main(["batch", *inputs, "--out", str(out), "--resume", *BATCH]) == 0
    assert len(read_results(out / "results.csv")) == 3


# --- FIFOs, devices and other non-regular files are refused before reading ------------------


@pytest.mark.parametrize("kind", ["FIFO", "/dev/zero", "folder"])
def test_a_waypoint_csv_that_is_not_a_regular_file_is_refused(tmp_path, capsys, kind):
    name = {"FIFO": "w.csv", "/dev/zero": "/dev/zero", "folder": "w.csv"}[kind]
    if kind == "FIFO":
        os.mkfifo(tmp_path / name)
    elif kind == "folder":
        (tmp_path / name).mkdir()
    task = _task(tmp_path, name)
    words = "is a directory" if kind == "folder" else "not a regular file"
    for cmd in (["check", str(task)], ["solve", str(task), "--out", str(tmp_path / "o")]):
        err = _one_line_error(capsys, main(cmd), 2, words)
        assert "waypoints.csv" in err and name in err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("kind", ["FIFO", "folder", "link to /dev/zero"])
def test_a_results_csv_that_is_not_a_regular_file_is_refused_on_resume(tmp_path, capsys, kind):
    out = tmp_path / "b"
    out.mkdir()
    results = out / "results.csv"
    if kind == "FIFO":
        os.mkfifo(results)
    elif kind == "folder":
        results.mkdir()
    else:
        results.symlink_to("/dev/zero")
    before = _tree(out)
    rc = main(["batch", NOMINAL, "--out", str(out), "--resume", *BATCH])
    words = "is a directory" if kind == "folder" else "is not a regular file"
    _one_line_error(capsys, rc, 2, f"results.csv: cannot read file: {words}")
    assert _tree(out) == before


# --- oversized fields, NUL characters, names too long ---------------------------------------

_HEADER = "x,y,z,alpha,beta,gamma\n0,0,0,0,0,0\n"
CSV_CASES = [
    ("200 kB field", _HEADER + '"' + "1" * 200_000 + '",0,0,0,0,0\n', "line 3: not CSV"),
    ("2 kB number", _HEADER + "1" * 2000 + ",0,0,0,0,0\n", "line 3, field 1: over 1000"),
    ("NUL byte", _HEADER + "5,0,\x000,0,0,0\n", "NUL byte"),
    ("800,000 rows", _HEADER + "1,2,3,0,0,0\n" * 800_000, "more than 1000 waypoints"),
    ("latin-1", (_HEADER + "5,0,0,0,0,0 # \xfc\n").encode("latin-1"), "not UTF-8"),
    ("over 10 MB", "x" * (10 * 2**20 + 1), "file too large"),
]


@pytest.mark.parametrize("case,content,words", CSV_CASES, ids=[c[0] for c in CSV_CASES])
def test_hostile_waypoint_csv_content_is_one_line(tmp_path, capsys, case, content, words):
    f = tmp_path / "w.csv"
    f.write_bytes(content if isinstance(content, bytes) else content.encode())
    err = _one_line_error(capsys, main(["check", str(_task(tmp_path, "w.csv"))]), 2, words)
    assert "w.csv" in err and "1111111111" not in err


def test_nul_characters_and_names_too_long(tmp_path, capsys):
    long = "o" * 300  # over NAME_MAX (255): ENAMETOOLONG
    cases = [
        (["check", str(_task(tmp_path, "a\x00b.csv", "nul.yaml"))], "contains a NUL character"),
        (["check", str(_task(tmp_path, long + ".csv", "long.yaml"))], "File name too long"),
        (["solve", NOMINAL, *SOLVE, "--out", str(tmp_path / "a\x00b")], "NUL character"),
        (["batch", NOMINAL, *BATCH, "--out", str(tmp_path / "a\x00b")], "NUL character"),
        (["batch", NOMINAL, *BATCH, "--out", str(tmp_path / long)], "File name too long"),
        (["view", str(tmp_path / long), "--no-browser"], "File name too long"),
        (["view", str(tmp_path / long / "x"), "--no-browser"], "File name too long"),
    ]
    for cmd, words in cases:
        _one_line_error(capsys, main(cmd), 2, words)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["long.yaml", "nul.yaml"]


# --- a removed working folder ---------------------------------------------------------------


def test_a_removed_working_folder(tmp_path, monkeypatch, capsys):
    out = tmp_path / "o"
    assert main(["solve", NOMINAL, *SOLVE, "--out", str(out)]) == 0
    gone = tmp_path / "gone"
    gone.mkdir()
    monkeypatch.chdir(gone)
    gone.rmdir()
    # an absolute --out is written as ever (the removed folder holds no output folder)
    assert main(["solve", NOMINAL, *SOLVE, "--out", str(out)]) == 0
    assert json.loads((out / "summary.json").read_text())["problem"] == "nominal-ok"
    # a relative one cannot be placed: one line, nothing written
    before = _tree(tmp_path)
    for cmd in (
        ["solve", NOMINAL, *SOLVE],  # the default --out is relative: out/<name>
        ["solve", NOMINAL, *SOLVE, "--out", "rel"],
        ["batch", NOMINAL, *BATCH, "--out", "rel"],
        ["workspace", NOMINAL, "--grid", "x=0:10:3", "--workers", "0", "--out", "rel"],
    ):
        _one_line_error(capsys, main(cmd), 2, "the working folder no longer exists")
    assert _tree(tmp_path) == before


# --- the root folder, a file that is not YAML -----------------------------------------------


def test_a_batch_into_the_root_folder_is_refused(capsys):
    had = os.path.lexists("/results.csv")
    _one_line_error(capsys, main(["batch", NOMINAL, "--out", "/", *BATCH]), 2, "root folder")
    with pytest.raises(ho.InputError, match="root folder"):
        run_batch([NOMINAL], "/", methods=["nominal"], workers=0, plots=False, timing=False)
    assert os.path.lexists("/results.csv") == had


def test_a_file_that_is_not_yaml_is_named_not_echoed(tmp_path, capsys):
    f = tmp_path / "passwd"
    f.write_text(
        "root:x:0:0:hunter2-secret:/root:/bin/bash\n"
        "daemon:x:1:1:another-secret:/usr/sbin:/usr/sbin/nologin\n"
    )
    for target in (f, Path("/etc/passwd")):
        if not target.is_file():
            continue
        err = _one_line_error(capsys, main(["check", str(target)]), 2, str(target))
        assert "lines 1 to" in err and "its text is not shown" in err
        assert "secret" not in err and "root:" not in err and "/bin/" not in err
