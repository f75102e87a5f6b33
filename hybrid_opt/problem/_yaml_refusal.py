"""Refusals of the guarded YAML reader and the one-line, bounded text of their messages.

A :class:`_Refused` carries its message and dotted field until
:func:`hybrid_opt.problem.load_yaml_file` turns it into a
:class:`~hybrid_opt.errors.ProblemFileError`. Every message escapes what it quotes
(``repr``-like) and clips it (lengths in characters), so that it stays one line.
"""

from __future__ import annotations

import re
from typing import Any

__all__ = [
    "_Refused",
    "_clip",
    "_describe",
    "_display_path",
    "_field",
    "_key_part",
    "_one_line",
    "_show",
]

_MSG_LIMIT = 80  # longest value shown in a message (characters, after escaping)
_FIELD_LIMIT = 160  # longest dotted field shown
_PATH_LIMIT = 240  # longest file name shown
_PLAIN_KEY_RE = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_-]*\Z")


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
