"""The one atomic-write helper: complete or absent, fsynced (the file and its folder), and the
only way the package writes a file."""

from __future__ import annotations

import ast
import os
import stat

import pytest

from conftest import ROOT
from hybrid_opt._runtime import atomic


def _record_fsyncs(monkeypatch) -> list[str]:
    kinds: list[str] = []
    real = os.fsync

    def fsync(fd):
        kinds.append("folder" if stat.S_ISDIR(os.fstat(fd).st_mode) else "file")
        return real(fd)

    monkeypatch.setattr(atomic.os, "fsync", fsync)
    return kinds


def test_write_atomic_fsyncs_the_file_then_its_folder(tmp_path, monkeypatch):
    kinds = _record_fsyncs(monkeypatch)
    target = atomic.write_atomic(tmp_path / "sub" / "a.csv", "x,y\r\n1,2\n")
    assert target.read_bytes() == b"x,y\r\n1,2\n"  # line ends as given, UTF-8
    assert kinds == ["file", "folder"]
    assert stat.S_IMODE(target.stat().st_mode) == 0o644
    assert [p.name for p in target.parent.iterdir()] == ["a.csv"]  # no temporary left


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path, monkeypatch):
    target = tmp_path / "summary.json"
    target.write_text("old")

    def broken(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(atomic.os, "replace", broken)
    with pytest.raises(OSError, match="disk full"):
        atomic.write_atomic(target, "new")
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["summary.json"]


def test_replace_atomic_fsyncs_the_finished_file_and_the_folder(tmp_path, monkeypatch):
    tmp = tmp_path / ".fig.png.tmp.png"
    tmp.write_bytes(b"\x89PNG")
    kinds = _record_fsyncs(monkeypatch)
    assert atomic.replace_atomic(tmp, tmp_path / "fig.png").read_bytes() == b"\x89PNG"
    assert kinds == ["file", "folder"] and not tmp.exists()


# Where the package may still write or rename by itself, and why.
ALLOWED = {
    # the helper itself
    ("hybrid_opt/_runtime/atomic.py", "*"),
    # a forked child's result, handed to its parent in a private temporary folder that is
    # removed at once: never a user's file, so it needs wholeness (the rename), not durability
    ("hybrid_opt/_runtime/forked.py", "open"),
    ("hybrid_opt/_runtime/forked.py", "rename"),
    # the staging of an output folder: whole folders and their files renamed into place (the
    # files were written by the helper; the folders are fsynced around the switch)
    ("hybrid_opt/outputs/_staging.py", "rename"),
    ("hybrid_opt/outputs/_staging.py", "replace"),
}
WRITES = {"write_text", "write_bytes", "mkstemp", "rename", "replace", "touch"}


def _writes(tree: ast.AST):
    """(kind, line) of each call that writes or moves a file."""
    for node in ast.walk(tree):
        if not isinstance(node, ast.Call):
            continue
        f = node.func
        name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", "")
        if name == "open":
            modes = [a.value for a in node.args[1:2] if isinstance(a, ast.Constant)]
            modes += [k.value.value for k in node.keywords if k.arg == "mode"]
            if any(isinstance(m, str) and set(m) & set("wax+") for m in modes):
                yield "open", node.lineno
        elif name in WRITES and isinstance(f, ast.Attribute):
            receiver = f.value
            is_os = isinstance(receiver, ast.Name) and receiver.id in ("os", "tempfile")
            # str.replace(a, b) has two arguments: not a file (Path.replace(target) has one)
            if name == "replace" and not is_os and (len(node.args) != 1 or node.keywords):
                continue
            yield name, node.lineno


def test_the_package_writes_files_only_through_the_helper():
    found = []
    for file in sorted((ROOT / "hybrid_opt").rglob("*.py")):
        rel = file.relative_to(ROOT).as_posix()
        for kind, line in _writes(ast.parse(file.read_text())):
            if (rel, "*") in ALLOWED or (rel, kind) in ALLOWED:
                continue
            if kind == "touch" and rel == "hybrid_opt/outputs/_staging.py":
                continue  # the staging folder's empty completion marker (fsynced with it)
            found.append(f"{rel}:{line}: {kind}")
    assert found == []


def test_the_scan_sees_a_direct_write(tmp_path):
    code = (
        "from pathlib import Path\n"
        "Path('x').write_text('y')\n"
        "open('z', 'w')\n"
        "open('r')\n"
        "import os\n"
        "os.replace('a', 'b')\n"
        "Path('t').replace(Path('u'))\n"
        "'text'.replace('a', 'b')\n"
    )
    found = sorted(k for k, _ in _writes(ast.parse(code)))
    assert found == ["open", "replace", "replace", "write_text"]


def test_write_atomic_streams_an_iterable_of_pieces(tmp_path):
    pieces = iter(["a,b\n", b"1,2\n", "3,4\n"])  # a generator: never joined in memory
    target = atomic.write_atomic(tmp_path / "w.csv", pieces)
    assert target.read_bytes() == b"a,b\n1,2\n3,4\n"
