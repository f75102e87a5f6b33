"""Writing an output folder so that a kill at any instant leaves the old run or the new one.

:func:`write_staged` fills a staging folder on the output folder's own file system, then
switches it in:

- **Sibling mode** (the usual case: ``--out`` is an ordinary folder): the staging folder is
  a hidden sibling ``.NAME.staging-*``; files of the earlier run that this one does not
  write are hard-linked into it; then one ``renameat2(RENAME_EXCHANGE)`` swaps it with
  ``--out`` (atomic: every instant sees one whole run). Where the file system cannot
  exchange, two renames do it (``--out`` aside as ``.NAME.old-*``, the staging folder in);
  a kill between them is repaired by the next run (below).
- **Inside mode** (``--out`` is a mount point, e.g. a Docker volume or a tmpfs, whose parent
  is another file system; or the working folder or one holding it, which a swap would pull
  from under the shell; or a folder holding more than regular files, a user's subfolder
  say): the staging folder is ``--out/.staging-*``, and the files are moved in one by one
  after a journal (``.switch.json``) lists them. This switch is not atomic at every
  instant: a kill part-way leaves the folder mixed, with the journal, and the next run into
  the folder completes the switch before anything else (or ``hybrid-opt`` on it does).

``--out`` given as a symbolic link writes into the folder it names (the link stays); the
root folder is refused, and so is a relative ``--out`` once the working folder is removed.

Nothing a run finds in the folder makes it write or remove outside it: the lock is opened
with ``O_NOFOLLOW`` (a symbolic link or another non-regular file in its place is refused);
recovery takes only real folders (never a symbolic link) as a staging folder or an earlier
run set aside, and a journal only as a regular file whose entries are plain names of the
types it is written with (anything else: the journal is dropped, nothing is moved).

A lock (``flock`` on ``.NAME.lock`` beside the folder, or ``.hybrid-opt.lock`` inside it in
inside mode) keeps two runs on one folder from interleaving: the second waits for the first
to finish writing (up to ``wait_s``) or refuses with a clear message. While it holds the lock
a run also removes what a killed run left behind (incomplete staging folders, a half-done
switch).
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import fcntl
import json
import os
import shutil
import stat
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path

from hybrid_opt._runtime.atomic import TEMP_SUFFIX, fsync_folder, temp_prefix, write_atomic
from hybrid_opt._runtime.interrupts import blocked
from hybrid_opt.errors import InputError

__all__ = ["MARKER", "hold_lock", "resolve_out", "shown", "write_staged"]

#: written into a staging folder once it is complete (a switch may then roll forward)
MARKER = ".complete"
JOURNAL = ".switch.json"
LOCK_INSIDE = ".hybrid-opt.lock"
_JOURNAL_MAX_BYTES = 1 << 20  # a journal lists file names: far below 1 MiB
_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def write_staged(
    out: str | Path,
    fill: Callable[[Path], None],
    *,
    wait_s: float = 60.0,
    replaces: Callable[[str], bool] | None = None,
) -> Path:
    """Write a folder of outputs atomically: ``fill(staging)`` writes the files, then they
    replace ``out``'s as one switch.

    Parameters
    ----------
    out : path
        The output folder (created if missing).
    fill : callable
        Writes the run's files into the staging folder it is given.
    wait_s : float
        How long to wait for another run writing the same folder, s.
    replaces : callable, optional
        ``replaces(name)``: the earlier run's files of that name are this run's to replace,
        so one it does not write is dropped, not kept (a plan file of a method this run did
        not certify must not stay beside its summary). Other files of the earlier run are
        kept.

    Raises
    ------
    InputError
        ``out`` is not a folder, cannot be written, or another run holds it for longer
        than ``wait_s``.
    """
    given = shown(out)
    # a symbolic link is followed: the files go into the folder it names, the link stays
    out = resolve_out(out)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {given}: exists and is not a directory")
    if out == out.parent:
        raise InputError(f"--out {given}: refusing to write outputs into the root folder")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        inside = out.is_dir() and not _swappable(out)
        lock_path = out / LOCK_INSIDE if inside else out.parent / f".{out.name}.lock"
        with hold_lock(lock_path, out, wait_s):
            if inside:
                _write_inside(out, fill, replaces)
            else:
                _write_sibling(out, fill, replaces)
    except OSError as exc:
        raise InputError(f"--out {out}: cannot write: {exc.strerror or exc}") from None
    return out


def resolve_out(out: str | Path) -> Path:
    """``out`` made absolute, symbolic links followed (the folder the files go into).

    Raises
    ------
    InputError
        ``out`` holds a NUL character, or is relative and the working folder has been
        removed (one line naming ``--out``).
    """
    given = shown(out)
    if "\x00" in os.fsdecode(out):
        raise InputError(f"--out {given}: the path contains a NUL character")
    if not os.path.isabs(out):
        try:
            os.getcwd()
        except FileNotFoundError:
            raise InputError(
                f"--out {given}: a relative path, and the working folder no longer exists "
                "(it was removed): give an absolute --out or change to a folder"
            ) from None
    return Path(os.path.realpath(out))


def shown(path: str | Path) -> str:
    """A path as messages show it: one line (control characters escaped), at most 200
    characters."""
    text = os.fsdecode(path)
    if not text.isprintable():
        text = repr(text)[1:-1]
    return text[:200]


def _working_folder() -> Path | None:
    """The working folder, resolved; None when it has been removed."""
    try:
        return Path(os.path.realpath(os.getcwd()))
    except FileNotFoundError:
        return None


def _is_mount_point(folder: Path) -> bool:
    """True if ``folder`` is on another file system than its parent (renames cannot cross)."""
    return os.stat(folder).st_dev != os.stat(folder.parent).st_dev


def _swappable(folder: Path) -> bool:
    """Whether an existing output folder may be swapped whole for its staging sibling: not a
    mount point, not the working folder nor one holding it (a swap would leave the shell in
    a deleted folder), and holding regular files only (anything else, a user's subfolder
    say, is not copied into the new run: the files are moved in, journaled, instead)."""
    if _is_mount_point(folder):
        return False
    cwd = _working_folder()  # a removed working folder lies in no existing folder
    if cwd is not None and (cwd == folder or folder in cwd.parents):
        return False
    with os.scandir(folder) as entries:
        return all(e.is_file(follow_symlinks=False) for e in entries)


_LOCK_FLAGS = os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC


def _open_lock(lock_path: Path, out: Path) -> int:
    """Open (or create) a lock file without following a symbolic link; refuse anything
    but a regular file in its place (a planted link or FIFO is not hybrid-opt's lock)."""
    try:
        fd = os.open(lock_path, _LOCK_FLAGS, 0o644)
    except OSError as exc:
        if exc.errno != errno.ELOOP:
            raise
        fd = -1
    if fd >= 0 and stat.S_ISREG(os.fstat(fd).st_mode):
        return fd
    if fd >= 0:
        os.close(fd)
    what = "a symbolic link" if fd < 0 else "not a regular file"
    raise InputError(
        f"--out {out}: the lock file {lock_path.name} is {what}, not hybrid-opt's lock; "
        "remove it and run again"
    )


@contextlib.contextmanager
def hold_lock(
    lock_path: str | Path, out: str | Path, wait_s: float, busy: str | None = None
) -> Iterator[None]:
    """Hold an exclusive ``flock`` on ``lock_path``; the file is removed on release.

    Removing a lock file is safe with the usual check: after locking, the path must still
    name the locked file (else another run removed it meanwhile, and we lock afresh).

    Parameters
    ----------
    lock_path : path
        The lock file (created; never through a symbolic link).
    out : path
        The folder it guards (named in messages).
    wait_s : float
        How long to wait for another holder, s (0: refuse at once).
    busy : str, optional
        The message when another holder keeps it longer than ``wait_s`` (default: another
        run is writing the folder).

    Raises
    ------
    InputError
        Another process holds the lock for longer than ``wait_s``, or ``lock_path`` is a
        symbolic link or another non-regular file.
    """
    lock_path = Path(lock_path)
    deadline = time.monotonic() + wait_s
    while True:
        fd = _open_lock(lock_path, Path(out))
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            if time.monotonic() >= deadline:
                raise InputError(
                    busy
                    or f"--out {out}: another hybrid-opt run is writing this folder (lock "
                    f"{lock_path.name} held for over {wait_s:g} s); try again when it is done"
                ) from None
            time.sleep(0.05)
            continue
        try:
            same = os.lstat(lock_path).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    try:
        yield
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(lock_path)
        os.close(fd)  # releases the lock


def _new_staging(directory: Path, prefix: str) -> Path:
    staging = Path(tempfile.mkdtemp(dir=directory, prefix=prefix))
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(staging, 0o777 & ~umask)  # mkdtemp makes it private; an output folder is not
    return staging


def _carry_over(old: Path, new: Path, replaces=None) -> None:
    """Hard-link the earlier run's files that the new one did not write into it, except
    those it ``replaces`` (a swapped folder holds regular files only, see
    :func:`_swappable`)."""
    for entry in old.iterdir():
        target = new / entry.name
        if entry.name in (MARKER, LOCK_INSIDE) or target.exists() or target.is_symlink():
            continue
        if replaces is not None and replaces(entry.name):
            continue
        if entry.is_file() and not entry.is_symlink():
            _link_or_copy(entry, target)


def _link_or_copy(src, dst) -> None:
    try:
        os.link(src, dst, follow_symlinks=False)
    except OSError:  # no hard links here: a copy, made durable like the run's own files
        shutil.copy2(src, dst, follow_symlinks=False)
        if not os.path.islink(dst):
            fd = os.open(dst, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths atomically (Linux renameat2); False where the system cannot."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    renameat2.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p]
    renameat2.argtypes += [ctypes.c_uint]
    rc = renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE)
    if rc == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP, errno.EXDEV):
        return False
    raise OSError(err, os.strerror(err))


def _recover_sibling(out: Path) -> None:
    """Repair what a killed run left beside ``out`` (the lock is held)."""
    parent, name = out.parent, out.name
    staged = sorted(parent.glob(f".{name}.staging-*"))
    olds = sorted(parent.glob(f".{name}.old-*"))
    if not out.exists():  # only real folders: a symbolic link planted there is not a run
        complete = [s for s in staged if _real_dir(s) and (s / MARKER).exists()]
        earlier = [o / "run" for o in olds if _real_dir(o) and _real_dir(o / "run")]
        if complete:  # killed between the two renames of a switch: roll forward
            os.rename(complete[-1], out)
        elif earlier:  # nothing new was complete: the earlier run comes back
            os.rename(earlier[-1], out)
    with contextlib.suppress(FileNotFoundError):
        (out / MARKER).unlink()
    for leftover in [*staged, *olds]:
        _remove(leftover)


def _write_sibling(out: Path, fill: Callable[[Path], None], replaces=None) -> None:
    _recover_sibling(out)
    staging = _new_staging(out.parent, f".{out.name}.staging-")
    try:
        fill(staging)
        if out.is_dir():
            _carry_over(out, staging, replaces)
        (staging / MARKER).touch()
        fsync_folder(staging)
        with blocked():
            if not out.exists():
                os.rename(staging, out)
            elif _exchange(staging, out):
                pass  # staging now holds the earlier run
            else:
                old = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.old-"))
                os.rename(out, old / "run")
                os.rename(staging, out)
                os.rename(old / "run", staging)
                os.rmdir(old)
            with contextlib.suppress(FileNotFoundError):
                (out / MARKER).unlink()
            fsync_folder(out.parent)
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def _real_dir(path: Path) -> bool:
    """A folder itself, not a symbolic link to one."""
    try:
        return stat.S_ISDIR(os.lstat(path).st_mode)
    except FileNotFoundError:
        return False


def _remove(path: Path) -> None:
    """Remove a leftover folder (a symbolic link itself, never what it points to)."""
    if path.is_symlink() or path.is_file():
        with contextlib.suppress(FileNotFoundError):
            path.unlink()
    else:
        shutil.rmtree(path, ignore_errors=True)


def _plain_name(name) -> bool:
    return isinstance(name, str) and name not in ("", ".", "..") and "/" not in name


def _names(value) -> bool:
    return isinstance(value, list) and all(_plain_name(f) for f in value)


def _read_journal(journal: Path) -> dict | None:
    """The plan a journal holds, or None unless it is a regular file (never followed
    through a symbolic link, never a FIFO) of the shape :func:`_write_inside` writes: a
    ``staging`` folder name ``.staging-*`` and lists of plain file names ``files`` and
    ``remove``."""
    flags = os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC
    try:
        fd = os.open(journal, flags)
    except OSError:
        return None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode) or info.st_size > _JOURNAL_MAX_BYTES:
            return None
        data = os.read(fd, _JOURNAL_MAX_BYTES + 1)
    except OSError:
        return None
    finally:
        os.close(fd)
    try:
        plan = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError):
        return None
    if not isinstance(plan, dict):
        return None
    name, files, remove = plan.get("staging"), plan.get("files"), plan.get("remove", [])
    if not (_plain_name(name) and name.startswith(".staging-")):
        return None
    if not (_names(files) and _names(remove)):
        return None
    return {"staging": name, "files": files, "remove": remove}


def _recover_inside(out: Path) -> None:
    """Complete a switch a killed run left half done inside ``out``; drop stale staging.

    The journal is trusted only as a regular file naming a staging folder that is a real
    folder inside ``out`` (not a symbolic link) and plain file names (no ``/``, no ``..``);
    any other journal is dropped and nothing is moved. Files are moved out of that folder
    only, and the journal's ``remove`` unlinks regular files of ``out`` only."""
    journal = out / JOURNAL
    # a journal never written (the helper's temporary names, and the older fixed one)
    leftovers = [*out.glob(f"{temp_prefix(JOURNAL)}*{TEMP_SUFFIX}"), out / f"{JOURNAL}.tmp"]
    for tmp in leftovers:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
    if journal.exists() or journal.is_symlink():
        plan = _read_journal(journal)
        if plan is not None:
            staging = out / plan["staging"]
            if _real_dir(staging):
                for f in plan["files"]:
                    src = staging / f
                    if src.exists() or src.is_symlink():
                        os.replace(src, out / f)
            for f in plan["remove"]:
                with contextlib.suppress(FileNotFoundError):
                    if stat.S_ISREG(os.lstat(out / f).st_mode):
                        (out / f).unlink()
        journal.unlink()
    for leftover in out.glob(".staging-*"):
        _remove(leftover)


def _write_inside(out: Path, fill: Callable[[Path], None], replaces=None) -> None:
    _recover_inside(out)
    staging = _new_staging(out, ".staging-")
    try:
        fill(staging)
        files = sorted(p.name for p in staging.iterdir())
        for name in files:  # a folder of ours would be a file of an earlier run: not moved over
            if (out / name).is_dir() and not (out / name).is_symlink():
                raise InputError(f"--out {out}: {name} is a folder; this run writes a file there")
        # the earlier run's files this one replaces without writing them: removed in the switch
        stale = sorted(
            p.name
            for p in out.iterdir()
            if replaces is not None
            and p.name not in files
            and p.is_file()
            and not p.is_symlink()
            and replaces(p.name)
        )
        plan = json.dumps({"staging": staging.name, "files": files, "remove": stale})
        fsync_folder(staging)
        with blocked():
            write_atomic(out / JOURNAL, plan)  # from here on the switch is completed, if killed
            for f in files:
                os.replace(staging / f, out / f)
            for f in stale:
                (out / f).unlink()
            (out / JOURNAL).unlink()
            fsync_folder(out)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
