"""The CSV a verification reads: its columns, its numbers and the precision they are printed
to, and the divided differences of a column in time with their error bounds.

A value's *quantum* q is how far the printed number may be from the value it stands for:
half a unit of its last printed digit (``250.25`` -> 0.005; ``1.5e-05`` -> 5e-7). A column
written at full precision (a value of 15 significant digits or more: ``repr`` of a float64,
``%.17g``) prints every value as the shortest text that reads back to the same float, so its
short values (``0.0``, ``236.2``) are exact too: there q is one unit in the last place of
the float (``numpy.spacing``), which also covers the rounding of the program that computed
it.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hybrid_opt.errors import InputError

__all__ = [
    "PATH_REQUIRED",
    "PROFILE_REQUIRED",
    "Table",
    "divided_differences",
    "quantum",
    "read_table",
]

LEGS = [f"l{i}" for i in range(1, 10)]
POSE = ["x", "y", "z", "alpha", "beta", "gamma"]
DELTA = ["delta_z", "delta_alpha", "delta_beta"]
#: the columns every path CSV has (docs/model.md)
PATH_REQUIRED = ["u", *POSE, *DELTA, *LEGS]
#: the columns every profile CSV has
PROFILE_REQUIRED = (
    ["t", "u"] + LEGS + [f"v{i}" for i in range(1, 10)] + [f"a{i}" for i in range(1, 10)]
)
#: groups of nine optional columns: all nine or none
GROUPS = {"f": [f"f{i}" for i in range(1, 10)], "j": [f"j{i}" for i in range(1, 10)]}
PATH_OPTIONAL = ["det_hex_ratio", "det_tri_ratio", "max_joint_angle_deg", "min_clearance"]
#: a float64 printed with this many significant digits is printed at full precision
FULL_DIGITS = 15
#: the largest file read (bytes): 50,000 rows of 56 columns at full precision are ~60 MB
MAX_BYTES = 200_000_000


@dataclass(frozen=True)
class Table:
    """A CSV's columns.

    Attributes
    ----------
    file : Path
    kind : str
        ``"path"`` or ``"profile"``.
    columns : tuple of str
        The header, in order.
    values : dict
        Column name -> float array (N,).
    quanta : dict
        Column name -> the quantum of each value (N,), in the column's unit.
    ignored : tuple of str
        Columns of neither layout (read and not checked).
    """

    file: Path
    kind: str
    columns: tuple[str, ...]
    values: dict[str, np.ndarray]
    quanta: dict[str, np.ndarray]
    ignored: tuple[str, ...]

    @property
    def rows(self) -> int:
        return len(self.values[self.columns[0]])

    def has(self, names) -> bool:
        return all(n in self.values for n in names)

    def stack(self, names) -> np.ndarray:
        """The columns ``names`` side by side, (N, len(names))."""
        return np.column_stack([self.values[n] for n in names])

    def q(self, names) -> np.ndarray:
        """Their quanta, (N, len(names))."""
        return np.column_stack([self.quanta[n] for n in names])

    def take(self, rows: np.ndarray) -> Table:
        """The table of the rows ``rows`` (indices, in order)."""
        return Table(
            self.file,
            self.kind,
            self.columns,
            {k: v[rows] for k, v in self.values.items()},
            {k: v[rows] for k, v in self.quanta.items()},
            self.ignored,
        )


def _digits(text: str) -> tuple[int, int]:
    """(decimals, significant digits) of a printed number: ``"-1.250e-03"`` -> (6, 4)."""
    s = text.strip().lstrip("+-")
    mantissa, _, exponent = s.lower().partition("e")
    whole, _, frac = mantissa.partition(".")
    exp = int(exponent) if exponent else 0
    digits = (whole + frac).lstrip("0")
    return len(frac) - exp, max(len(digits), 1)


def quantum(texts: list[str], values: np.ndarray) -> np.ndarray:
    """The quantum of each printed value of one column (see the module), (N,)."""
    info = [_digits(t) for t in texts]
    if max(sig for _, sig in info) >= FULL_DIGITS:
        return np.spacing(np.abs(values))
    return np.array([0.5 * 10.0 ** (-dec) for dec, _ in info])


def _kind(file: Path, header: list[str], task: bool = False) -> str:
    """``"path"`` or ``"profile"`` by the header, or an InputError naming what is missing
    (a ``segment`` column exactly when ``task``)."""
    have = set(header)
    if "segment" in have and not task:
        raise InputError(
            f"{file}: a task's CSV (a 'segment' column): verify it against the task's YAML "
            "file (its waypoints), not a problem's"
        )
    if task and "segment" not in have:
        raise InputError(
            f"{file}: no 'segment' column: a task (waypoints or dwells) is verified on its "
            "own CSVs (<method>_path.csv, <method>_profile.csv of solve TASK)"
        )
    kind = "profile" if "t" in have else "path"
    need = PROFILE_REQUIRED if kind == "profile" else PATH_REQUIRED
    missing = [c for c in need if c not in have]
    if missing and not (have & {"u", "x", "l1", "t"}):
        raise InputError(
            f"{file}: not a path or profile CSV of hybrid_opt (a path CSV has u, x..gamma, "
            "delta_z..delta_beta, l1..l9; a profile CSV t, u, l1..l9, v1..v9, a1..a9; "
            f"this header starts {', '.join(header[:4])[:60] or '(empty)'!r})"
        )
    if missing:
        shown = ", ".join(missing[:6]) + (", ..." if len(missing) > 6 else "")
        raise InputError(f"{file}: a {kind} CSV without the columns {shown}")
    for name, group in GROUPS.items():
        got = [c for c in group if c in have]
        if got and len(got) < 9:
            raise InputError(
                f"{file}: columns {name}1..{name}9 come as a set of nine; this file has "
                f"{', '.join(got)} only"
            )
    if kind == "path" and "j1" in have:
        raise InputError(f"{file}: a path CSV with jerk columns j1..j9 (a profile's)")
    if len(header) != len(have):
        twice = sorted({c for c in header if header.count(c) > 1})
        raise InputError(f"{file}: the column {twice[0]} appears twice")
    return kind


def read_table(file: str | Path, *, task: bool = False) -> Table:
    """Read a path or profile CSV (docs/model.md's columns; any other columns are kept as
    ``ignored``); ``task``: a task's CSV, its ``segment`` column first.

    Raises
    ------
    InputError
        The file is missing or unreadable, empty, of another layout (the message names the
        file and what is missing), a row of another length, or a value that is not a finite
        number (named by row and column).
    """
    file = Path(file)
    try:
        if file.stat().st_size > MAX_BYTES:
            raise InputError(f"{file}: larger than {MAX_BYTES // 1_000_000} MB")
        text = file.read_text(encoding="utf-8", errors="strict")
    except FileNotFoundError:
        raise InputError(f"{file}: no such file") from None
    except IsADirectoryError:
        raise InputError(f"{file}: a directory, not a CSV file") from None
    except UnicodeDecodeError:
        raise InputError(f"{file}: not a text file (not UTF-8)") from None
    except OSError as exc:
        raise InputError(f"{file}: cannot be read: {exc.strerror or exc}") from None
    lines = [row for row in csv.reader(text.removeprefix("\ufeff").splitlines()) if row]
    if not lines:
        raise InputError(f"{file}: empty: a path or profile CSV has a header and rows")
    header = [h.strip() for h in lines[0]]
    kind = _kind(file, header, task)
    body = lines[1:]
    if not body:
        raise InputError(f"{file}: a header and no rows")
    texts: list[list[str]] = [[] for _ in header]
    for r, row in enumerate(body):
        if len(row) != len(header):
            raise InputError(
                f"{file}: row {r} (line {r + 2}) has {len(row)} values for {len(header)} columns"
            )
        for c, cell in enumerate(row):
            texts[c].append(cell.strip())
    known = {*PATH_REQUIRED, *PROFILE_REQUIRED, *PATH_OPTIONAL, *GROUPS["f"], *GROUPS["j"]}
    if task:
        known.add("segment")
    values, quanta = {}, {}
    for c, name in enumerate(header):
        if name not in known:
            continue
        try:
            col = np.array([float(s) for s in texts[c]])
        except ValueError:
            bad = next(r for r, s in enumerate(texts[c]) if not _is_number(s))
            raise InputError(
                f"{file}: row {bad} (line {bad + 2}), column {name}: {texts[c][bad][:40]!r} is "
                "not a number"
            ) from None
        if not np.all(np.isfinite(col)):
            bad = int(np.flatnonzero(~np.isfinite(col))[0])
            raise InputError(f"{file}: row {bad} (line {bad + 2}), column {name}: not finite")
        values[name] = col
        quanta[name] = quantum(texts[c], col)
    ignored = tuple(h for h in header if h not in known)
    return Table(file, kind, tuple(header), values, quanta, ignored)


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def divided_differences(
    t: np.ndarray, y: np.ndarray, q: np.ndarray, order: int
) -> tuple[np.ndarray, np.ndarray]:
    """``order! * y[t_k, ..., t_k+order]`` (the order-th divided difference, scaled) for every
    window of ``order + 1`` consecutive rows, and a bound of its error from the values'
    quanta ``q``.

    For a function with a bounded order-th derivative the scaled divided difference is a
    weighted average of that derivative over the window (the Peano kernel of the divided
    difference is a positive B-spline of unit integral): within the derivative's bounds.

    Parameters
    ----------
    t : np.ndarray, shape (N,)
        Increasing times, s.
    y, q : np.ndarray, shape (N, C)
        Values and their quanta.
    order : int
        1, 2 or 3.

    Returns
    -------
    value, error : np.ndarray, shape (N - order, C)
    """
    d, e = np.asarray(y, dtype=float), np.asarray(q, dtype=float)
    for k in range(1, order + 1):
        span = (t[k:] - t[:-k])[:, None]
        d = (d[1:] - d[:-1]) / span
        e = (e[1:] + e[:-1]) / span
    scale = float(np.prod(np.arange(1, order + 1)))
    return scale * d, scale * e
