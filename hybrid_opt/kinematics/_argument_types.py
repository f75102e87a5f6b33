"""Argument checks at the top of the public entry points: a value of the wrong type becomes
an :class:`~hybrid_opt.errors.InputError` of one line that names the argument, instead of an
``AttributeError`` deep inside.

The layers above import :func:`require` from here (a problem in
:mod:`hybrid_opt.problem._problem_argument`, a path in :mod:`hybrid_opt.paths._path_argument`).
"""

from __future__ import annotations

from hybrid_opt.errors import InputError

__all__ = ["describe", "require"]


def describe(value) -> str:
    """A short description of a value for a message: its type, and a short repr of a string
    or a number (``str 'text'``, ``NoneType``, ``list of 3``)."""
    kind = type(value).__name__
    if value is None:
        return "None"
    if isinstance(value, str | int | float):
        text = repr(value)
        return f"{kind} {text if len(text) <= 40 else text[:37] + '...'}"
    if isinstance(value, list | tuple):
        return f"{kind} of {len(value)}"
    return kind


def require(value, kind: type | tuple, name: str, what: str) -> None:
    """Refuse ``value`` unless it is an instance of ``kind``.

    Parameters
    ----------
    value : object
        The argument as given.
    kind : type or tuple of type
        What it must be.
    name : str
        The argument's name (``problem``, ``path``).
    what : str
        What it must be, in words, for the message (``"a Problem (hybrid_opt.load_problem)"``).

    Raises
    ------
    InputError
        ``"<name> must be <what>, got <describe(value)>"``.
    """
    if not isinstance(value, kind):
        raise InputError(f"{name} must be {what}, got {describe(value)}")
