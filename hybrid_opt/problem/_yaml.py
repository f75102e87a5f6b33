"""A guarded YAML reader for problem and robot files.

:func:`load_yaml_file` reads a file and returns the mapping it holds; every bad input, however
hostile, becomes a :class:`~hybrid_opt.errors.ProblemFileError` with a one-line, bounded
message naming the file (and the dotted field, where there is one). Nothing else is raised,
nothing is read past the size cap and no input makes it recurse, hang or use memory out of
proportion to the cap.

How it reads
------------
The path is looked at first (``stat``; symlinks followed): a directory, FIFO, device or socket
is refused without being opened, and a file over ``max_bytes`` without being read. It is then
opened with ``O_NONBLOCK`` (so a FIFO swapped in meanwhile cannot block), checked again and read
to at most ``max_bytes + 1`` bytes. The bytes must be UTF-8 (a UTF-8 byte-order mark is
dropped) with no NUL or other character YAML forbids. The text is parsed into YAML *events* by
PyYAML (libyaml's ``CParser`` when PyYAML was built with it, else its pure-Python parser) and
the Python value is built here from the event stream, in a loop with an explicit stack, so
that:

- anchors (``&a``) and aliases (``*a``) are refused outright: a problem file has no use for
  them, and refusing them makes "billion laughs" expansion impossible;
- nesting deeper than ``max_depth`` collections and more than ``max_nodes`` nodes are refused
  as soon as the parser reaches them, before the rest of the file is parsed;
- a duplicate key in a mapping is an error naming its dotted field (``margins.stroke``), and
  every key must be a string;
- plain scalars are resolved with the YAML 1.2 core schema, not PyYAML's YAML 1.1 one.

Scalars (YAML 1.2 core schema)
------------------------------
================================  ==============================================
plain scalar                      value
================================  ==============================================
``null``, ``Null``, ``NULL``,     ``None``
``~``, empty
``true``/``True``/``TRUE``,       ``True``/``False``; ``yes``, ``no``, ``on``,
``false``/``False``/``FALSE``     ``off``, ``y``, ``n`` stay strings
``[-+]?[0-9]+``                   ``int`` in base 10 (``0777`` is 777)
``0o[0-7]+``, ``0x[0-9a-fA-F]+``  ``int`` in base 8 / 16 (``-0x1F`` is a string)
``1e-1``, ``1E5``, ``.5``,        ``float``; PyYAML's YAML 1.1 resolver reads
``+1.5e-3``, ``1.``               ``1e-1`` as a string
``.inf``, ``-.inf``, ``.nan``     ``float`` (the validator refuses non-finite)
anything else                     ``str`` (also ``1_000``, ``0b1``, ``2024-01-01``)
================================  ==============================================

Quoted scalars are strings. An integer beyond the range of a float (about 1.8e308) is refused:
no field can use it and converting it to a float would raise ``OverflowError`` later. The
explicit core tags ``!!str``, ``!!int``, ``!!float``, ``!!bool``, ``!!null``, ``!!seq`` and
``!!map`` are honoured; the non-specific tag ``!`` makes a scalar a string; any other tag
(``!!python/object``, ``!!binary``, ``!!set``, ``!!timestamp``, local ``!tags``) is refused.
The YAML 1.1 merge key ``<<`` is refused too. Control characters written as escapes in
double-quoted strings (``"\\e"``, ``"\\0"``) are kept, for the validator to judge; a lone
surrogate (``"\\ud800"``) is refused. Every message escapes what it quotes (``repr``-like) and
clips it, so that it stays one line of bounded length.

Limits (defaults): 10 MiB, 64 levels, 100,000 nodes. With libyaml the slowest refusal of a
10 MiB file takes about 0.5 s; the pure-Python parser is about ten times slower.
"""

from __future__ import annotations

import errno
import os
import re
import stat
import sys
from typing import Any

import yaml

from hybrid_opt.errors import ProblemFileError

__all__ = [
    "DEFAULT_MAX_BYTES",
    "DEFAULT_MAX_DEPTH",
    "DEFAULT_MAX_NODES",
    "HAVE_LIBYAML",
    "load_yaml_file",
    "parse_yaml_text",
]

DEFAULT_MAX_BYTES = 10 * 2**20
"""Largest file read, in bytes (10 MiB; a problem file is about 1 KiB)."""

DEFAULT_MAX_DEPTH = 64
"""Deepest nesting of collections; the top-level mapping is level 1."""

DEFAULT_MAX_NODES = 100_000
"""Most nodes (scalars, lists and mappings, keys included) in one file."""

HAVE_LIBYAML = bool(getattr(yaml, "__with_libyaml__", False)) and hasattr(yaml, "CSafeLoader")
"""Whether PyYAML's libyaml parser (the fast back-end) is available."""

_MSG_LIMIT = 80  # longest value shown in a message (characters, after escaping)
_FIELD_LIMIT = 160  # longest dotted field shown
_PATH_LIMIT = 240  # longest file name shown
_INT_DIGITS_LIMIT = 400  # 1.8e308 has 309 digits; longer literals are refused unconverted

_TAG_PREFIX = "tag:yaml.org,2002:"
_STR, _INT, _FLOAT, _BOOL, _NULL, _SEQ, _MAP = (
    _TAG_PREFIX + t for t in ("str", "int", "float", "bool", "null", "seq", "map")
)

# YAML 1.2.2, section 10.3.2 (core schema): one pattern, the matching group names the kind
_CORE_RE = re.compile(
    r"""(?:
      (?P<null>~|null|Null|NULL|)
    | (?P<true>true|True|TRUE)
    | (?P<false>false|False|FALSE)
    | (?P<int10>[-+]?[0-9]+)
    | (?P<int8>0o[0-7]+)
    | (?P<int16>0x[0-9a-fA-F]+)
    | (?P<float>[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?)
    | (?P<inf>[-+]?\.(?:inf|Inf|INF))
    | (?P<nan>\.(?:nan|NaN|NAN))
    )\Z""",
    re.VERBOSE,
)
_INTS = frozenset(("int10", "int8", "int16"))
_FLOATS = frozenset(("float", "inf", "nan"))

# characters YAML 1.2 does not allow in a stream (section 5.1), besides NUL
_FORBIDDEN_RE = re.compile("[^\t\n\r\x20-\x7e\x85\xa0-\ud7ff\ue000-\ufffd\U00010000-\U0010ffff]")
_PLAIN_KEY_RE = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_-]*\Z")
_SURROGATE_RE = re.compile("[\ud800-\udfff]")  # only a "\\ud800" escape can make one

_BOMS = (
    (b"\xff\xfe\x00\x00", "UTF-32"),
    (b"\x00\x00\xfe\xff", "UTF-32"),
    (b"\xff\xfe", "UTF-16"),
    (b"\xfe\xff", "UTF-16"),
)


class _Refused(Exception):
    """Internal: a refusal with its dotted field (``None``: where the parser is)."""

    def __init__(self, field: str | None, message: str):
        super().__init__(message)
        self.field = field
        self.message = message


# --- message helpers --------------------------------------------------------------------------


def _clip(text: str, limit: int, *, keep_tail: bool = False) -> str:
    if len(text) <= limit:
        return text
    return "..." + text[-(limit - 3) :] if keep_tail else text[: limit - 3] + "..."


def _show(value: Any, limit: int = _MSG_LIMIT) -> str:
    """Render ``value`` for a message: repr-escaped (one line) and at most ``limit`` chars."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    return _clip(repr(value), limit)


def _one_line(text: str, limit: int) -> str:
    """Escape whatever would break a line (control characters) and clip to ``limit``."""
    if not text.isprintable():
        text = repr(text)[1:-1]
    return _clip(text, limit)


def _display_path(path: str) -> str:
    """The file name as shown in messages: unchanged when printable and not too long."""
    if not path.isprintable():
        path = repr(path)[1:-1]
    return _clip(path, _PATH_LIMIT, keep_tail=True)


def _key_part(key: str) -> str:
    return _clip(key, 40) if _PLAIN_KEY_RE.match(key) else _show(key, 40)


def _field(parts: list[str]) -> str:
    # list items are numbered like pydantic's locations: ``start.2``; a long path keeps its
    # last whole parts
    text = ".".join(parts)
    if len(text) <= _FIELD_LIMIT:
        return text
    tail = text[-(_FIELD_LIMIT - 3) :]
    cut = tail.find(".")
    return "..." + (tail[cut + 1 :] if 0 <= cut < len(tail) - 1 else tail)


def _tag_name(tag: str) -> str:
    if tag.startswith(_TAG_PREFIX):
        tag = "!!" + tag[len(_TAG_PREFIX) :]
    return _one_line(tag, 60)


def _describe(value: Any) -> str:
    if value is None:
        return "nothing (an empty document)"
    if isinstance(value, list):
        return "a list"
    if isinstance(value, bool):
        return f"the boolean {str(value).lower()}"
    if isinstance(value, int | float):
        return f"the number {_show(value)}"
    return f"the string {_show(value)}"


# --- reading the bytes ------------------------------------------------------------------------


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


# --- scalars ----------------------------------------------------------------------------------


def _kind_of(text: str) -> str | None:
    """The core-schema kind of a scalar's text (``"int10"``, ``"float"``...), or ``None``."""
    m = _CORE_RE.match(text)
    return m.lastgroup if m is not None else None


def _to_int(text: str, kind: str) -> int:
    if kind == "int10" and len(text) < 19:  # the common case: no range to check
        return int(text)
    digits = text.lstrip("+-")
    if len(digits) > _INT_DIGITS_LIMIT:
        raise _Refused(None, f"integer too large ({len(digits)} digits)")
    value = int(text[2:], 8 if kind == "int8" else 16) if kind != "int10" else int(text)
    if abs(value) > sys.float_info.max:
        raise _Refused(None, f"integer too large ({_show(text)}; the limit is about 1.8e308)")
    return value


def _to_float(text: str, kind: str) -> float:
    if kind == "inf":
        return float("-inf") if text.startswith("-") else float("inf")
    if kind == "nan":
        return float("nan")
    return float(text)


def _resolve_plain(text: str) -> Any:
    """A plain, untagged scalar by the YAML 1.2 core schema."""
    kind = _kind_of(text)
    if kind is None:
        return text
    if kind in _INTS:
        return _to_int(text, kind)
    if kind in _FLOATS:
        return _to_float(text, kind)
    return None if kind == "null" else kind == "true"


def _scalar(event: yaml.ScalarEvent) -> Any:
    tag, text = event.tag, event.value
    if not text.isascii() and (bad := _SURROGATE_RE.search(text)) is not None:
        code = f"U+{ord(bad.group()):04X}"
        raise _Refused(None, f"not valid Unicode (an escape makes the lone surrogate {code})")
    if tag is None:
        return _resolve_plain(text) if event.implicit[0] else text
    if tag in ("!", _STR):
        return text
    kind = _kind_of(text)
    if tag == _INT:
        if kind in _INTS:
            return _to_int(text, kind)
        raise _Refused(None, f"{_show(text)} is not an integer (tagged !!int)")
    if tag == _FLOAT:
        if kind in _INTS:
            return float(_to_int(text, kind))
        if kind in _FLOATS:
            return _to_float(text, kind)
        raise _Refused(None, f"{_show(text)} is not a number (tagged !!float)")
    if tag == _BOOL:
        if kind in ("true", "false"):
            return kind == "true"
        raise _Refused(None, f"{_show(text)} is not true or false (tagged !!bool)")
    if tag == _NULL:
        if kind == "null":
            return None
        raise _Refused(None, f"{_show(text)} is not null (tagged !!null)")
    raise _Refused(None, f"unsupported YAML tag {_tag_name(tag)}")


# --- events to values -------------------------------------------------------------------------


def _make_parser(text: str, backend: str) -> Any:
    if backend == "auto":
        backend = "c" if HAVE_LIBYAML else "python"
    if backend == "c":
        if not HAVE_LIBYAML:
            raise ValueError("backend 'c' needs PyYAML built with libyaml")
        return yaml.CSafeLoader(text)
    if backend == "python":
        return yaml.SafeLoader(text)
    raise ValueError(f"backend must be 'auto', 'c' or 'python', got {backend!r}")


def _syntax_error(exc: yaml.YAMLError) -> _Refused:
    mark = getattr(exc, "problem_mark", None)
    problem = getattr(exc, "problem", None)
    if isinstance(exc, yaml.reader.ReaderError):
        problem = getattr(exc, "reason", None)
    where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
    if problem and "nesting depth" in str(problem):  # libyaml's own limit (1,000 levels)
        return _Refused("", f"nested too deeply{where} (more than the YAML parser's limit)")
    what = f": {_one_line(str(problem), 100)}" if problem else ""
    return _Refused("", f"not valid YAML{where}{what}")


class _Frame:
    """An open collection on the build stack."""

    __slots__ = ("container", "key", "parts", "want_key")

    def __init__(self, container: dict | list, parts: list[str]):
        self.container = container
        self.parts = parts
        self.key: str | None = None  # the key whose value comes next (mappings)
        self.want_key = isinstance(container, dict)

    def child_parts(self) -> list[str]:
        """Dotted-path parts of the node that comes next in this collection."""
        if isinstance(self.container, list):
            return [*self.parts, str(len(self.container))]
        return [*self.parts, _key_part(self.key or "")]

    def add(self, value: Any) -> None:
        if isinstance(self.container, list):
            self.container.append(value)
        else:
            self.container[self.key] = value
            self.want_key = True


def _take_key(frame: _Frame, event: yaml.ScalarEvent) -> None:
    key = _scalar(event)
    if not isinstance(key, str):
        raise _Refused(None, f"key {_show(key)} is not a string (quote it if it is a name)")
    if key == "<<" and event.tag is None and event.implicit[0]:
        raise _Refused(None, "the YAML merge key '<<' is not supported")
    if key in frame.container:
        raise _Refused(_field([*frame.parts, _key_part(key)]), "duplicate key")
    frame.key = key
    frame.want_key = False


def _where(stack: list[_Frame]) -> str:
    """Dotted field of the node the parser is at (a key: its mapping)."""
    if not stack:
        return ""
    top = stack[-1]
    return _field(top.parts if top.want_key else top.child_parts())


def _build(loader: Any, max_depth: int, max_nodes: int) -> dict:
    """Build the document from ``loader``'s events with an explicit stack (no recursion)."""
    stack: list[_Frame] = []
    try:
        return _build_from(loader, stack, max_depth, max_nodes)
    except _Refused as exc:
        if exc.field is None:
            exc.field = _where(stack)
        raise


def _build_from(loader: Any, stack: list[_Frame], max_depth: int, max_nodes: int) -> dict:
    root: dict | None = None
    documents = 0
    nodes = 0
    while True:
        event = loader.get_event()
        if isinstance(event, yaml.ScalarEvent) and stack and event.anchor is None:
            # the common case first
            nodes += 1
            if nodes > max_nodes:
                raise _Refused(None, f"too many YAML nodes (more than {max_nodes})")
            top = stack[-1]
            if top.want_key:
                _take_key(top, event)
            else:
                top.add(_scalar(event))
            continue
        if isinstance(event, yaml.StreamEndEvent):
            break
        if isinstance(event, yaml.DocumentStartEvent):
            documents += 1
            if documents > 1:
                raise _Refused("", "holds more than one YAML document (a second '---')")
            continue
        if isinstance(event, yaml.StreamStartEvent | yaml.DocumentEndEvent):
            continue
        if isinstance(event, yaml.SequenceEndEvent | yaml.MappingEndEvent):
            stack.pop()
            continue

        if isinstance(event, yaml.AliasEvent):
            name = _one_line(str(event.anchor), 40)
            raise _Refused(None, f"YAML aliases (*{name}) are not supported")
        if event.anchor is not None:
            name = _one_line(str(event.anchor), 40)
            raise _Refused(None, f"YAML anchors (&{name}) are not supported")
        nodes += 1
        if nodes > max_nodes:
            raise _Refused(None, f"too many YAML nodes (more than {max_nodes})")
        top = stack[-1] if stack else None

        if isinstance(event, yaml.ScalarEvent):  # the whole document is a scalar
            value = _scalar(event)
            raise _Refused("", f"must be a YAML mapping of fields, got {_describe(value)}")

        # a list or a mapping starts
        is_map = isinstance(event, yaml.MappingStartEvent)
        if top is not None and top.want_key:
            kind = "mapping" if is_map else "list"
            raise _Refused(None, f"a {kind} cannot be a mapping key (keys must be strings)")
        if event.tag not in (None, "!", _MAP if is_map else _SEQ):
            raise _Refused(None, f"unsupported YAML tag {_tag_name(event.tag)}")
        if top is None and not is_map:
            raise _Refused("", "must be a YAML mapping of fields, got a list")
        if len(stack) >= max_depth:
            raise _Refused(None, f"nested too deeply (more than {max_depth} levels)")
        container: dict | list = {} if is_map else []
        if top is None:
            root = container
            stack.append(_Frame(container, []))
        else:
            parts = top.child_parts()
            top.add(container)
            stack.append(_Frame(container, parts))
    if root is None:
        raise _Refused("", f"must be a YAML mapping of fields, got {_describe(None)}")
    return root


def _parse(text: str, max_depth: int, max_nodes: int, backend: str) -> dict:
    _check_characters(text)
    loader = _make_parser(text, backend)
    try:
        return _build(loader, max_depth, max_nodes)
    except yaml.YAMLError as exc:
        raise _syntax_error(exc) from None
    except _Refused:
        raise
    except (RecursionError, MemoryError) as exc:
        raise _Refused("", f"too complex to read ({type(exc).__name__})") from None
    except Exception as exc:  # last resort: the contract is a ProblemFileError, always
        raise _Refused("", f"could not be read as YAML ({type(exc).__name__})") from None
    finally:
        try:
            loader.dispose()
        except Exception:
            pass


def _check_limits(max_bytes: int, max_depth: int, max_nodes: int) -> None:
    for name, value in (
        ("max_bytes", max_bytes),
        ("max_depth", max_depth),
        ("max_nodes", max_nodes),
    ):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{name} must be a positive integer, got {value!r}")


def parse_yaml_text(
    text: str,
    source: str = "<inline>",
    *,
    max_bytes: int = DEFAULT_MAX_BYTES,
    max_depth: int = DEFAULT_MAX_DEPTH,
    max_nodes: int = DEFAULT_MAX_NODES,
    backend: str = "auto",
) -> dict:
    """Parse YAML text that must hold one mapping, with the checks of :func:`load_yaml_file`.

    Parameters
    ----------
    text : str
        The YAML text. A leading byte-order mark (U+FEFF) is dropped.
    source : str, optional
        Name of the text in messages (a file name, or ``"<inline>"``).
    max_bytes : int, optional
        Largest size of ``text`` encoded as UTF-8, in bytes.
    max_depth : int, optional
        Deepest nesting of lists and mappings (the top-level mapping is level 1).
    max_nodes : int, optional
        Most nodes: scalars, lists and mappings, keys included.
    backend : {"auto", "c", "python"}, optional
        PyYAML's event parser: libyaml's (``"c"``), the pure-Python one, or ``"c"`` when
        available (``"auto"``). Both give the same values; syntax messages may differ.

    Returns
    -------
    dict
        The top-level mapping, keys strings, scalars resolved by the YAML 1.2 core schema.

    Raises
    ------
    ProblemFileError
        For every bad input, with a one-line message of bounded length naming ``source`` and,
        where there is one, the dotted field.
    ValueError
        A limit is not a positive integer or ``backend`` is unknown (a programming error).
    """
    _check_limits(max_bytes, max_depth, max_nodes)
    shown = _display_path(str(source))
    try:
        if not isinstance(text, str):
            raise _Refused("", f"YAML text must be a str, got {type(text).__name__}")
        if len(text) > max_bytes:  # a code point is at least one byte
            raise _Refused("", f"text too large (more than {max_bytes} bytes, the limit)")
        try:
            size = len(text.encode("utf-8"))
        except UnicodeEncodeError as exc:
            raise _Refused(
                "", f"not UTF-8 text (lone surrogate {_show(text[exc.start])} at {exc.start})"
            ) from None
        if size > max_bytes:
            raise _Refused("", f"text too large ({size} bytes; the limit is {max_bytes} bytes)")
        text = text.removeprefix("\ufeff")
        _make_parser("", backend).dispose()  # an unknown backend is a ValueError, not bad input
        return _parse(text, max_depth, max_nodes, backend)
    except _Refused as exc:
        raise ProblemFileError(shown, exc.field or "", exc.message) from None


def load_yaml_file(
    path: str | os.PathLike,
    *,
    max_bytes: int = DEFAULT_MAX_BYTES,
    max_depth: int = DEFAULT_MAX_DEPTH,
    max_nodes: int = DEFAULT_MAX_NODES,
    backend: str = "auto",
) -> dict:
    """Read a problem or robot YAML file that must hold one mapping.

    Parameters
    ----------
    path : str or os.PathLike
        The file. It must be a regular file (a FIFO, a device or a directory is refused
        without reading from it); symlinks are followed.
    max_bytes : int, optional
        Largest file, in bytes (10 MiB). A larger file is refused from its size, and never
        more than ``max_bytes + 1`` bytes are read (a file that grows while read).
    max_depth : int, optional
        Deepest nesting of lists and mappings (64; the top-level mapping is level 1).
    max_nodes : int, optional
        Most nodes: scalars, lists and mappings, keys included (100,000).
    backend : {"auto", "c", "python"}, optional
        PyYAML's event parser, see :func:`parse_yaml_text`.

    Returns
    -------
    dict
        The top-level mapping: keys are strings, scalars are resolved by the YAML 1.2 core
        schema (see the module's notes), anchors, aliases and duplicate keys are refused.

    Raises
    ------
    ProblemFileError
        For every bad input (unreadable, too large, not UTF-8, not YAML, refused YAML, not a
        mapping), with a one-line message of bounded length naming the file and, where there
        is one, the dotted field: ``p.yaml: margins.stroke: duplicate key``.
    ValueError
        A limit is not a positive integer or ``backend`` is unknown (a programming error).

    Examples
    --------
    >>> from hybrid_opt.problem._yaml import load_yaml_file
    >>> load_yaml_file("problems/paper.yaml")["samples"]
    101
    """
    _check_limits(max_bytes, max_depth, max_nodes)
    _make_parser("", backend).dispose()
    name = os.fsdecode(path) if isinstance(path, str | bytes | os.PathLike) else str(path)
    shown = _display_path(name)
    try:
        data = _read_bytes(name, max_bytes)
        text = _decode(data)
        return _parse(text, max_depth, max_nodes, backend)
    except _Refused as exc:
        raise ProblemFileError(shown, exc.field or "", exc.message) from None
