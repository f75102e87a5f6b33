"""Reading and editing the CSVs the verify tests feed back to ``verify``."""

from __future__ import annotations

import numpy as np


def edit_cell(src, dst, row: int, column: str, value: float) -> None:
    """Copy a CSV with one cell changed (``row`` 0 = the first data row), at full precision."""
    lines = src.read_text().splitlines()
    header = lines[0].split(",")
    cells = lines[row + 1].split(",")
    cells[header.index(column)] = repr(float(value))
    lines[row + 1] = ",".join(cells)
    dst.write_text("\n".join(lines) + "\n")


def columns(file) -> dict[str, np.ndarray]:
    """A CSV's columns by name."""
    data = np.genfromtxt(file, delimiter=",", names=True)
    return {k: np.asarray(data[k]) for k in data.dtype.names}
