"""A workspace map's grids: the pose grid from ``axis=lo:hi:n`` strings (x, y, z in mm;
alpha, beta, gamma in rad), the Delta grid, and the margins of the singularity-free
condition (ratios dimensionless, stroke mm)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hybrid_opt.errors import InputError

__all__ = ["AXES", "Grid", "Margins", "parse_grid"]

#: pose axes of the grid, in the column order of a pose: mm, mm, mm, rad, rad, rad
AXES = ("x", "y", "z", "alpha", "beta", "gamma")
_MAX_AXIS = 10_000
_POS_LIMIT, _ANG_LIMIT = 10_000.0, 2 * math.pi


@dataclass(frozen=True)
class Margins:
    """The singularity-free condition's margins: ratios (dimensionless), stroke (mm), and
    the bounds of Delta; with force limits, the caps (N) and the load whose static leg forces
    must keep within them; with joint limits, the 18 joints' tilt limits (rad, the order of
    :data:`~hybrid_opt.kinematics.JOINT_NAMES`); with a leg diameter (mm), the clearance
    margin (mm) every pair's axis distance less the diameter must keep (the order of
    :data:`~hybrid_opt.kinematics.PAIRS`)."""

    det_hex_ratio: float = 0.1
    det_tri_ratio: float = 0.1
    stroke: float = 0.0
    delta_bounds: tuple[float, float] = (0.0, 1.0)
    force_caps: tuple[float, ...] | None = None
    load: object = None
    joint_limits: tuple[float, ...] | None = None
    leg_diameter: float | None = None
    clearance: float = 0.0

    @property
    def clearance_min(self) -> float | None:
        """The least axis distance of two legs, mm (``leg_diameter + clearance``); None
        without a leg diameter (no clearance condition)."""
        return None if self.leg_diameter is None else self.leg_diameter + self.clearance


@dataclass(frozen=True)
class Grid:
    """A pose grid: the values of each axis (a fixed axis has one value).

    Attributes
    ----------
    axes : tuple of tuple of float
        For x, y, z (mm), alpha, beta, gamma (rad), in that order.
    """

    axes: tuple[tuple[float, ...], ...]

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(a) for a in self.axes)

    @property
    def size(self) -> int:
        return math.prod(self.shape)

    def poses(self, lo: int, hi: int) -> np.ndarray:
        """Poses ``lo..hi-1`` of the grid (C order over x, y, z, alpha, beta, gamma), (n, 6)."""
        idx = np.unravel_index(np.arange(lo, hi), self.shape)
        return np.stack([np.asarray(a)[i] for a, i in zip(self.axes, idx, strict=True)], axis=1)

    def pose_text(self, lo: int, hi: int) -> list[str]:
        """The six pose columns of poses ``lo..hi-1`` as CSV text, each value ``.6g``
        (``x,y,z,alpha,beta,gamma``, no trailing comma), each distinct (x, y) part and (z,
        alpha, beta, gamma) part of the range formatted once."""
        text = [[f"{v:.6g}" for v in a] for a in self.axes]
        outer, inner = np.divmod(np.arange(lo, hi), math.prod(self.shape[2:]))
        parts = []
        for index, axes in ((outer, (0, 1)), (inner, (2, 3, 4, 5))):
            firsts = np.unique(index)
            cols = np.unravel_index(firsts, tuple(self.shape[a] for a in axes))
            columns = [[text[a][i] for i in c.tolist()] for a, c in zip(axes, cols, strict=True)]
            words = zip(*columns, strict=True)
            parts.append(dict(zip(firsts.tolist(), map(",".join, words), strict=True)))
        head, tail = parts
        return [f"{head[o]},{tail[i]}" for o, i in zip(outer.tolist(), inner.tolist(), strict=True)]


def _axis_values(name: str, spec: str) -> tuple[float, ...]:
    parts = spec.split(":")
    try:
        nums = [float(p) for p in parts]
    except ValueError:
        raise InputError(f"--grid {name}={spec[:60]}: give lo:hi:n or one value") from None
    if len(nums) == 1:
        vals = (nums[0],)
    elif len(nums) == 3:
        lo, hi, n = nums
        if not n.is_integer() or not 1 <= n <= _MAX_AXIS:
            raise InputError(f"--grid {name}: n must be an integer in 1..{_MAX_AXIS}, got {n:g}")
        if hi < lo or (n == 1 and hi != lo):
            raise InputError(f"--grid {name}: need lo <= hi (and lo == hi for n = 1)")
        vals = tuple(np.linspace(lo, hi, int(n)).tolist())
    else:
        raise InputError(f"--grid {name}={spec[:60]}: give lo:hi:n or one value")
    limit = _POS_LIMIT if name in AXES[:3] else _ANG_LIMIT
    if not all(math.isfinite(v) and abs(v) <= limit for v in vals):
        unit = "mm" if name in AXES[:3] else "rad"
        raise InputError(f"--grid {name}: values must be finite and within +-{limit:g} {unit}")
    return vals


def parse_grid(specs: Sequence[str], orientation: str | Sequence[float] = (0.0, 0.0, 0.0)) -> Grid:
    """Build a :class:`Grid` from ``axis=lo:hi:n`` (or ``axis=value``) strings.

    Parameters
    ----------
    specs : sequence of str
        Each ``x``, ``y``, ``z`` (mm) or ``alpha``, ``beta``, ``gamma`` (rad) at most once;
        ``n`` values from ``lo`` to ``hi`` inclusive. An axis not given is 0 (positions) or
        the ``orientation``'s value (angles).
    orientation : str or sequence of float
        ``"a,b,g"`` (rad) for the angles not on the grid.

    Raises
    ------
    InputError
        An unknown or repeated axis, a malformed range, values out of bounds.
    """
    if isinstance(orientation, str):
        try:
            orient = [float(v) for v in orientation.split(",")]
        except ValueError:
            orient = []
        if len(orient) != 3:
            raise InputError(f"--orientation {orientation[:60]}: give alpha,beta,gamma in rad")
    else:
        orient = [float(v) for v in orientation]
    if not all(math.isfinite(v) and abs(v) <= _ANG_LIMIT for v in orient):
        raise InputError("--orientation: angles must be finite and within +-2 pi rad")
    values: dict[str, tuple[float, ...]] = {}
    for spec in specs:
        name, eq, rng = spec.partition("=")
        name = name.strip().lower()
        if not eq or name not in AXES:
            raise InputError(f"--grid {spec[:60]}: give AXIS=lo:hi:n, AXIS one of {AXES}")
        if name in values:
            raise InputError(f"--grid {name}: given twice")
        values[name] = _axis_values(name, rng.strip())
    defaults = {"x": (0.0,), "y": (0.0,), "z": (0.0,)}
    defaults.update({a: (v,) for a, v in zip(AXES[3:], orient, strict=True)})
    return Grid(tuple(values.get(a, defaults[a]) for a in AXES))


def _delta_grid(mode: str, n: int | None, bounds: tuple[float, float]) -> np.ndarray:
    """The Delta values to try, (K, 3): a scalar grid on the diagonal, or the full
    per-freedom product (the diagonal's values among them)."""
    if mode not in ("scalar", "per-freedom"):
        raise InputError(f"--delta: {mode!r}: give scalar or per-freedom")
    lo, hi = bounds
    if mode == "scalar":
        k = 21 if n is None else n
        if isinstance(k, bool) or not 2 <= k <= 1001:
            raise InputError(f"--deltas: {k}: give 2..1001 values for a scalar Delta")
        d = _short_values(lo, hi, k)
        return np.repeat(d[:, None], 3, axis=1)
    k = 6 if n is None else n
    if isinstance(k, bool) or not 2 <= k <= 21:
        raise InputError(f"--deltas: {k}: give 2..21 values per freedom")
    d = _short_values(lo, hi, k)
    return np.stack(np.meshgrid(d, d, d, indexing="ij"), axis=-1).reshape(-1, 3)


def _short_values(lo: float, hi: float, k: int) -> np.ndarray:
    """``k`` values from ``lo`` to ``hi``, each inner one the float of its 12-digit decimal
    (0.3, not linspace's 0.30000000000000004): the Deltas evaluated are those the files
    print."""
    d = np.linspace(lo, hi, k)
    inner = np.array([float(f"{v:.12g}") for v in d[1:-1].tolist()])
    d[1:-1] = np.clip(inner, lo, hi)
    return d
