"""Scalars of the guarded YAML reader, resolved by the YAML 1.2 core schema.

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
explicit core tags ``!!str``, ``!!int``, ``!!float``, ``!!bool`` and ``!!null`` are honoured on
scalars; the non-specific tag ``!`` makes a scalar a string; any other tag is refused. A lone
surrogate (``"\\ud800"``) is refused. Values carry no units.
"""

from __future__ import annotations

import re
import sys
from typing import Any

import yaml

from hybrid_opt.problem._yaml_refusal import _one_line, _Refused, _show

__all__ = ["_MAP", "_SEQ", "_scalar", "_tag_name"]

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

_SURROGATE_RE = re.compile("[\ud800-\udfff]")  # only a "\\ud800" escape can make one


def _tag_name(tag: str) -> str:
    if tag.startswith(_TAG_PREFIX):
        tag = "!!" + tag[len(_TAG_PREFIX) :]
    return _one_line(tag, 60)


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
