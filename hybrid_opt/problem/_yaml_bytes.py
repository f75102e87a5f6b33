"""Reading a YAML file's bytes safely: stat and kind checks, a capped read, UTF-8 decoding.

The path is looked at first (``stat``; symlinks followed): a directory, FIFO, device or socket
is refused without being opened, and a file over ``max_bytes`` without being read. It is then
opened with ``O_NONBLOCK`` (so a FIFO swapped in meanwhile cannot block), checked again and
read to at most ``max_bytes + 1`` bytes. The bytes must be UTF-8 (a UTF-8 byte-order mark is
dropped) with no NUL or other character YAML forbids. Sizes in bytes, offsets from 0, lines
and columns from 1.
"""

from __future__ import annotations

import errno
import os
import re
import stat

from hybrid_opt.errors import InputError
from hybrid_opt.problem._yaml_refusal import _MSG_LIMIT, _one_line, _Refused

__all__ = ["_check_characters", "_decode", "_read_bytes", "_read_capped", "read_regular_file"]

# characters YAML 1.2 does not allow in a stream (section 5.1), besides NUL
_FORBIDDEN_RE = re.compile("[^\t\n\r\x20-\x7e\x85\xa0-\ud7ff\ue000-\ufffd\U00010000-\U0010ffff]")

_BOMS = (
    (b"\xff\xfe\x00\x00", "UTF-32"),
    (b"\x00\x00\xfe\xff", "UTF-32"),
    (b"\xff\xfe", "UTF-16"),
    (b"\xfe\xff", "UTF-16"),
)


def _kind(mode: int) -> str:
    for test, name in (
        (stat.S_ISFIFO, "a FIFO"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISSOCK, "a socket"),
    ):
        if test(mode):
            return name
    return "a special file"


def _open_error(path: str, exc: OSError) -> str:
    code = exc.errno
    if code == errno.ENOENT:
        if os.path.islink(path):
            return "cannot read file: not found (a dangling symlink)"
        return "cannot read file: not found"
    if code == errno.ELOOP:
        return "cannot read file: symlink loop (too many levels of symbolic links)"
    if code == errno.EISDIR:
        return "cannot read file: is a directory"
    if code == errno.ENOTDIR:
        return "cannot read file: not found (a parent in the path is not a directory)"
    if code in (errno.EACCES, errno.EPERM):
        return "cannot read file: Permission denied"
    reason = exc.strerror or type(exc).__name__
    return f"cannot read file: {_one_line(reason, _MSG_LIMIT)}"


def _read_capped(fd: int, max_bytes: int) -> bytes:
    """Read at most ``max_bytes + 1`` bytes; refuse (``_Refused``) when there are more."""
    limit = max_bytes + 1
    chunks: list[bytes] = []
    total = 0
    while total < limit:
        chunk = os.read(fd, min(limit - total, 1 << 20))
        if not chunk:
            break
        chunks.append(chunk)
        total += len(chunk)
    if total > max_bytes:
        raise _Refused("", f"file too large (more than {max_bytes} bytes, the limit)")
    return b"".join(chunks)


def _check_kind(st: os.stat_result) -> None:
    if stat.S_ISDIR(st.st_mode):
        raise _Refused("", "cannot read file: is a directory")
    if not stat.S_ISREG(st.st_mode):
        raise _Refused("", f"cannot read file: is not a regular file ({_kind(st.st_mode)})")


def _read_bytes(path: str, max_bytes: int) -> bytes:
    # a device, FIFO or directory is refused from stat() alone: opening some devices acts
    try:
        _check_kind(os.stat(path))
    except OSError as exc:
        raise _Refused("", _open_error(path, exc)) from None
    except ValueError:  # an embedded NUL
        raise _Refused("", "cannot read file: the file name contains a NUL character") from None
    # O_NONBLOCK: should the file have been swapped for a FIFO since, open() does not block
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
    flags |= getattr(os, "O_BINARY", 0) | getattr(os, "O_NOCTTY", 0)
    try:
        fd = os.open(path, flags)
    except OSError as exc:
        raise _Refused("", _open_error(path, exc)) from None
    try:
        try:
            st = os.fstat(fd)
        except OSError as exc:
            raise _Refused("", _open_error(path, exc)) from None
        _check_kind(st)  # what was opened, not what was looked at
        if st.st_size > max_bytes:
            raise _Refused(
                "", f"file too large ({st.st_size} bytes; the limit is {max_bytes} bytes)"
            )
        try:
            return _read_capped(fd, max_bytes)
        except OSError as exc:
            raise _Refused("", _open_error(path, exc)) from None
    finally:
        os.close(fd)


def _decode(data: bytes) -> str:
    """UTF-8 bytes to text (a UTF-8 byte-order mark dropped), refusing anything else."""
    for bom, name in _BOMS:
        if data.startswith(bom):
            raise _Refused(
                "",
                f"not UTF-8 text (starts with a {name} byte-order mark, byte "
                f"0x{data[0]:02x} at offset 0): save it as UTF-8",
            )
    nul = data.find(b"\x00")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        at = exc.start
        if nul == -1 or at < nul:
            line = data.count(b"\n", 0, at) + 1
            byte = f"0x{data[at]:02x}"
            raise _Refused(
                "", f"not UTF-8 text (byte {byte} at offset {at}, line {line})"
            ) from None
        text = ""
    if nul != -1:
        raise _Refused("", f"not UTF-8 text (NUL byte 0x00 at offset {nul}; a binary file?)")
    return text.removeprefix("\ufeff")


def _check_characters(text: str) -> None:
    if "\x00" in text:
        at = text.index("\x00")
        raise _Refused("", f"not UTF-8 text (NUL character at offset {at}; a binary file?)")
    bad = _FORBIDDEN_RE.search(text)
    if bad is not None:
        at = bad.start()
        line = text.count("\n", 0, at) + 1
        column = at - (text.rfind("\n", 0, at) + 1) + 1
        raise _Refused(
            "",
            f"contains the control character U+{ord(bad.group()):04X} at line {line}, "
            f"column {column}, which YAML does not allow",
        )


def read_regular_file(path: str | os.PathLike, max_bytes: int, shown: str | None = None) -> bytes:
    """The bytes of a regular file of at most ``max_bytes``: a FIFO, a device or a folder is
    refused before it is opened (nothing blocks), and what was opened is checked again.

    Raises
    ------
    InputError
        ``"<shown>: <why>"`` (``shown``: how the file is named in the message; default its
        path): not a regular file, unreadable, a NUL in its name, or too large.
    """
    try:
        return _read_bytes(os.fspath(path), max_bytes)
    except _Refused as exc:
        raise InputError(f"{shown or os.fspath(path)}: {exc.message}") from None
