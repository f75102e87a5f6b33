"""Files written so that they are complete or absent, and durable once written.

:func:`write_atomic` writes a temporary file beside the target (``.NAME.XXXXXXXX.tmp``, in
the same folder so the rename cannot cross file systems), fsyncs it, renames it over the
target and fsyncs the folder, so that after a crash or a kill the target holds the old
content or the new one, never a part. Every file the tool writes goes through it.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

__all__ = ["TEMP_SUFFIX", "fsync_folder", "replace_atomic", "temp_prefix", "write_atomic"]

#: the suffix of the temporary files of :func:`write_atomic`
TEMP_SUFFIX = ".tmp"


def temp_prefix(name: str) -> str:
    """The prefix of the temporary files of :func:`write_atomic` for a target ``name``."""
    return f".{name}."


def fsync_folder(folder: str | Path) -> None:
    """Make the entries of ``folder`` (names created, renamed or removed in it) durable."""
    fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_atomic(path: str | Path, data, *, mode: int = 0o644) -> Path:
    """Replace ``path`` with ``data`` atomically and durably; returns ``path``.

    Parameters
    ----------
    path : str or Path
        The target; its folder is created if missing.
    data : str, bytes or an iterable of them
        The content; text is written as UTF-8 with its line ends as given. An iterable is
        written piece by piece (a large file is never held whole in memory).
    mode : int
        The permissions of the file (a temporary file is private until chmod): results
        are ordinary files, 0644 by default.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    pieces = [data] if isinstance(data, str | bytes | bytearray) else data
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=temp_prefix(path.name), suffix=TEMP_SUFFIX)
    try:
        with os.fdopen(fd, "wb") as fh:
            os.fchmod(fh.fileno(), mode)
            for piece in pieces:
                fh.write(piece.encode("utf-8") if isinstance(piece, str) else piece)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    fsync_folder(path.parent)
    return path


def replace_atomic(tmp: str | Path, path: str | Path) -> Path:
    """Move a finished file ``tmp`` (written by a library that wants a file name: an image, a
    video encoder) over ``path`` in the same folder, as :func:`write_atomic` does: the file
    fsynced, renamed, the folder fsynced. Returns ``path``."""
    fd = os.open(tmp, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
    os.replace(tmp, path)
    fsync_folder(Path(path).parent)
    return Path(path)
