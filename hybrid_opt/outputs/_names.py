"""Safe file-system names made from problem names.

A problem's ``name`` comes from its file and may be anything: ``../../etc``, ``/abs/path``,
an empty string, 5,000 characters, a NUL or a newline. :func:`slug` turns it into one safe
path component and :func:`default_out_dir` into a directory that is always strictly inside
the output root (``out/<slug>``).

Rules of :func:`slug`
---------------------
1. Letters are transliterated to ASCII where Unicode can (NFKD, accents dropped:
   ``Bahn-über-Ösen`` becomes ``Bahn-uber-Osen``).
2. Every run of other characters (separators ``/`` and ``\\``, spaces, NUL, newlines, ``:``,
   non-ASCII left over...) becomes one ``_``; only ASCII letters, digits, ``-``, ``_`` and
   ``.`` remain.
3. Leading ``.``, ``-`` and ``_`` and trailing ``.``, ``_`` and spaces are stripped, so the
   result is never hidden, never taken for an option, never ``.`` or ``..``.
4. Windows device names (``CON``, ``NUL``, ``COM1``, ``LPT9``..., also with an extension)
   get a ``_`` after the device part: ``CON_``, ``nul_.txt``.
5. Nothing left gives ``problem``.
6. A result longer than ``max_len`` (or a name of more than ``4 * max_len`` characters) is
   cut and ends in ``-`` and 8 hex digits of the SHA-256 of the original name, so two long
   names that share a beginning still differ.

Different names can give the same slug (``a/b`` and ``a b`` both give ``a_b``); only
truncated names carry a hash.
"""

from __future__ import annotations

import hashlib
import re
import unicodedata
from pathlib import Path

__all__ = ["default_out_dir", "slug"]

_FALLBACK = "problem"
_HASH_LEN = 8
_MIN_LEN = _HASH_LEN + 2  # room for one character, "-" and the hash
_DISALLOWED_RE = re.compile(r"[^A-Za-z0-9._-]+")
_WINDOWS_DEVICES = frozenset(
    ["CON", "PRN", "AUX", "NUL", "CONIN$", "CONOUT$"]
    + [f"COM{i}" for i in range(10)]
    + [f"LPT{i}" for i in range(10)]
)


def _ascii(name: str) -> str:
    decomposed = unicodedata.normalize("NFKD", name)
    return "".join(c for c in decomposed if not unicodedata.combining(c))


def _digest(name: str) -> str:
    data = name.encode("utf-8", "surrogatepass")
    return hashlib.sha256(data).hexdigest()[:_HASH_LEN]


def _clean(text: str) -> str:
    text = _DISALLOWED_RE.sub("_", text)
    return text.lstrip("._-").rstrip("._ ")


def _not_a_device(text: str) -> str:
    base, dot, rest = text.partition(".")
    return f"{base}_{dot}{rest}" if base.upper() in _WINDOWS_DEVICES else text


def slug(name: str, max_len: int = 64) -> str:
    """Make one safe path component from a problem name.

    Parameters
    ----------
    name : str
        The problem name, any text (a non-string is converted with ``str``).
    max_len : int, optional
        Longest result, in characters (at least 10).

    Returns
    -------
    str
        A non-empty name of ASCII letters, digits, ``-``, ``_`` and ``.`` that does not start
        with ``.``, ``-`` or ``_``, is not ``.`` or ``..`` and is at most ``max_len`` long; a
        cut name ends in ``-`` and 8 hex digits of a hash of ``name``.

    Raises
    ------
    ValueError
        ``max_len`` is below 10.

    Examples
    --------
    >>> slug("paper-example")
    'paper-example'
    >>> slug("../../etc/passwd")
    'etc_passwd'
    >>> slug("Bahn-über-Ösen")
    'Bahn-uber-Osen'
    >>> slug("")
    'problem'
    """
    if isinstance(max_len, bool) or not isinstance(max_len, int) or max_len < _MIN_LEN:
        raise ValueError(f"max_len must be an integer >= {_MIN_LEN}, got {max_len!r}")
    name = name if isinstance(name, str) else str(name)
    # keep the work bounded for a huge name: only its beginning can survive the cut
    text = _clean(_ascii(name[: 4 * max_len]))
    if len(name) <= 4 * max_len:
        whole = _not_a_device(text) if text else _FALLBACK
        if len(whole) <= max_len:
            return whole
    # cut, with a hash of the whole name (the part before the first dot is then never a
    # Windows device name: it ends in the hash)
    keep = max_len - _HASH_LEN - 1
    head = _clean(text[:keep]) or _FALLBACK[:keep]
    return f"{head}-{_digest(name)}"


def default_out_dir(name: str, root: str | Path = Path("out")) -> Path:
    """The default output directory of a problem: ``root / slug(name)``.

    Parameters
    ----------
    name : str
        The problem name, any text.
    root : str or Path, optional
        The directory of all outputs (``out``).

    Returns
    -------
    Path
        A direct child of ``root``, whatever ``name`` holds (``..``, ``/abs``, ``""``...).

    Examples
    --------
    >>> default_out_dir("../../x").as_posix()
    'out/x'
    """
    return Path(root) / slug(name)
