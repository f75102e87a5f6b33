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

Scalars
-------
Plain scalars are resolved by the YAML 1.2 core schema, as the table of
:mod:`hybrid_opt.problem._yaml_scalars` shows (``1e-1`` is a float, ``yes`` a string).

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

import os
from typing import Any

import yaml

from hybrid_opt.errors import ProblemFileError
from hybrid_opt.problem._yaml_bytes import _check_characters, _decode, _read_bytes
from hybrid_opt.problem._yaml_refusal import (
    _describe,
    _display_path,
    _field,
    _key_part,
    _one_line,
    _Refused,
    _show,
)
from hybrid_opt.problem._yaml_scalars import _MAP, _SEQ, _scalar, _tag_name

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
            if isinstance(value, str):  # not shown: the file may be anything (a password file)
                first, last = event.start_mark.line + 1, event.end_mark.line + 1
                lines = f"line {first}" if first == last else f"lines {first} to {last}"
                got = f"a string ({lines}; its text is not shown): not a problem or robot file?"
            else:
                got = _describe(value)
            raise _Refused("", f"must be a YAML mapping of fields, got {got}")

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
