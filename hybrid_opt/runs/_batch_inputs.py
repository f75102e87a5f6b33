"""The problem files of a batch: the files, folders and glob patterns given, in order,
each file once."""

from __future__ import annotations

import glob
import os
from collections.abc import Iterable
from pathlib import Path

from hybrid_opt.errors import InputError

__all__ = ["collect_inputs"]

_SUFFIXES = (".yaml", ".yml")


def _folder_files(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if p.suffix.lower() in _SUFFIXES and not p.is_dir())


def collect_inputs(inputs: Iterable[str]) -> list[Path]:
    """The problem files that inputs name, in order, each once.

    Parameters
    ----------
    inputs : iterable of str
        Problem files (any file given by name is taken, so a corrupt one becomes a row),
        folders (their ``*.yaml`` and ``*.yml`` files, not recursive: a ``robots/``
        subfolder is left alone) and glob patterns (``**`` recursive; sorted).

    Returns
    -------
    list of Path
        Without duplicates (the same file through two inputs counts once).

    Raises
    ------
    InputError
        No inputs, a name that is neither a file nor a folder, a folder without problem
        files, or a pattern that matches nothing.
    """
    files: list[Path] = []
    inputs = list(inputs)
    if not inputs:
        raise InputError("batch: no inputs (give problem files, folders or glob patterns)")
    for item in inputs:
        if any(c in item for c in "*?["):
            matches = sorted(glob.glob(item, recursive=True))
            found = []
            for m in matches:
                p = Path(m)
                if p.is_dir():
                    found += _folder_files(p)
                elif p.suffix.lower() in _SUFFIXES:
                    found.append(p)
            if not found:
                raise InputError(f"batch: {item[:200]}: the pattern matches no .yaml file")
            files += found
            continue
        p = Path(item)
        try:
            is_dir = p.is_dir()
            exists = os.path.lexists(p)
        except (OSError, ValueError) as exc:
            raise InputError(f"batch: {item[:200]}: unusable path: {exc}") from None
        if is_dir:
            found = _folder_files(p)
            if not found:
                raise InputError(f"batch: {item[:200]}: the folder holds no .yaml or .yml file")
            files += found
        elif exists:
            files.append(p)
        else:
            raise InputError(f"batch: {item[:200]}: no such file or folder")
    seen: set[str] = set()
    out = []
    for p in files:
        key = os.path.realpath(p)
        if key not in seen:
            seen.add(key)
            out.append(p)
    return out
