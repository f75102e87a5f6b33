"""Pydantic's validation errors as one-line messages naming the file and the dotted field.

:func:`_validate` validates a mapping with a spec; its first error (a mistyped key before the
field it leaves missing) becomes a :class:`~hybrid_opt.errors.ProblemFileError` whose message
names the file and the dotted field, e.g.
``problems/x.yaml: margins.det_hex_ratio: must be a finite number``. A mistyped key is named
with the closest valid key (``did you mean 'home_height'?``). Values keep the files' units
(mm, rad, s).
"""

from __future__ import annotations

import difflib
import typing

import numpy as np
from pydantic import BaseModel, ValidationError

from hybrid_opt.errors import ProblemFileError

__all__ = ["_plain", "_validate"]


def _plain(value):
    """A field's value as a file would hold it (for validation)."""
    if isinstance(value, BaseModel):
        return value.model_dump()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


def _format_loc(loc: tuple) -> str:
    """``("waypoints", 3, "pose")`` -> ``waypoints[3].pose`` (union tags left out)."""
    out = ""
    for p in loc:
        if p in ("ring", "rows"):
            continue
        if isinstance(p, int):
            out += f"[{p}]"
            continue
        text = str(p)
        if not text.isprintable() or len(text) > 80:  # a newline must not split the line
            text = repr(text[:80])
        out += f".{text}" if out else text
    return out


def _model_at(root: type[BaseModel], loc: tuple) -> type[BaseModel] | None:
    """The model class whose fields hold the last part of ``loc`` (for key suggestions)."""
    model: type[BaseModel] | None = root
    for part in loc[:-1]:
        if part in ("ring", "rows") or model is None:
            continue
        field = model.model_fields.get(str(part))
        model = None if field is None else _find_model(field.annotation)
    return model


def _find_model(tp) -> type[BaseModel] | None:
    if isinstance(tp, type) and issubclass(tp, BaseModel):
        return tp
    for arg in typing.get_args(tp):
        found = _find_model(arg)
        if found is not None:
            return found
    return None


def _message(root: type[BaseModel], err: dict) -> str:
    kind = err["type"]
    if kind == "missing":
        return "required field is missing"
    if kind == "extra_forbidden":
        model = _model_at(root, err["loc"])
        key = str(err["loc"][-1])
        close = difflib.get_close_matches(key, list(model.model_fields) if model else [], n=1)
        return f"unknown field {key!r}" + (f" (did you mean {close[0]!r}?)" if close else "")
    if kind in ("model_type", "dict_type"):
        return f"must be a mapping of fields, got {err.get('input')!r}"
    msg = err["msg"]
    return msg[len("Value error, ") :] if msg.startswith("Value error, ") else msg


def _validate(model: type[BaseModel], data, source: str, prefix: str = ""):
    """Validate ``data`` with a pydantic model; the first error (a mistyped key before the
    field it leaves missing) becomes a ProblemFileError naming the dotted field."""
    try:
        return model.model_validate(data)
    except ValidationError as err:
        errors = err.errors()
        first = next((e for e in errors if e["type"] == "extra_forbidden"), errors[0])
        loc = _format_loc(first["loc"])
        field = f"{prefix}{loc}" if loc else prefix.rstrip(".")
        raise ProblemFileError(source, field, _message(model, first)) from None
