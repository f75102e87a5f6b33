"""``--out`` checked before a command plans anything: a folder that can be written, or one
line naming ``--out`` and why not (a user who gave an unwritable path learns it at once,
not after the planning)."""

from __future__ import annotations

import tempfile
from pathlib import Path

from hybrid_opt.errors import InputError
from hybrid_opt.outputs._staging import _swappable, resolve_out, shown

__all__ = ["check_out"]


def _probe(folder: Path) -> None:
    """Make and remove an unnamed temporary file in ``folder`` (raises OSError when the
    folder cannot be written)."""
    with tempfile.TemporaryFile(dir=folder):
        pass


def check_out(out: str | Path, *, inside: bool = False) -> Path:
    """Check that the output folder ``out`` can be written, before any planning.

    Parameters
    ----------
    out : path
        The ``--out`` folder (a symbolic link is followed, as the writers do).
    inside : bool
        The command writes its files into ``out`` itself (``batch``): ``out`` is created
        and a temporary file made and removed in it. Otherwise (``solve``, ``workspace``:
        a folder staged beside ``out`` and switched in, :func:`write_staged`) ``out``'s
        parent is created and probed, or ``out`` itself where the files are staged inside
        it (a mount point, the working folder).

    Returns
    -------
    Path
        ``out``, resolved.

    Raises
    ------
    InputError
        ``out`` exists and is not a folder, is the root folder, holds a NUL character, is
        relative while the working folder is removed, or it (or its parent) cannot be
        created or written; one line naming ``--out``.
    """
    given = shown(out)
    try:
        path = resolve_out(out)
        if path.exists() and not path.is_dir():
            raise InputError(f"--out {given}: exists and is not a directory")
        if path == path.parent:
            raise InputError(f"--out {given}: refusing to write outputs into the root folder")
        if inside:
            path.mkdir(parents=True, exist_ok=True)
            _probe(path)
        else:
            path.parent.mkdir(parents=True, exist_ok=True)
            _probe(path if path.is_dir() and not _swappable(path) else path.parent)
    except (FileExistsError, NotADirectoryError):
        raise InputError(f"--out {given}: cannot write: a part of the path is a file") from None
    except OSError as exc:  # no permission, a name too long, a read-only file system
        raise InputError(f"--out {given}: cannot write: {exc.strerror or exc}") from None
    return path
