"""Rigorous enclosures of a planned path and of its u-derivative over intervals of u.

Every path of the planners has the form

    pose(u)  = P0 + (P1 - P0) s(u) + [offset(u), 0, 0, 0],   s(u) = 35u^4 - 84u^5 + 70u^6 - 20u^7
    delta(u) = Delta(u)                                        (1 column, or 3: z, alpha, beta)

with ``q(u) = [pose(u), delta(u)]`` in (mm, rad, 1) and u in [0, 1]. The offset and Delta are
pieces (:mod:`hybrid_opt.paths._pieces`) that enclose themselves over intervals of u; ``P1 -
P0`` is an interval that contains the exact difference.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hybrid_opt.errors import InputError
from hybrid_opt.kinematics import Interval
from hybrid_opt.paths._pieces import ConstantPiece, Piece, _check_u, septic_enclosure

__all__ = ["PathBox", "PathEnclosure"]


@dataclass(frozen=True)
class PathBox:
    """Enclosures of a path over M intervals of u.

    Attributes
    ----------
    q, dq : Interval, shape (M, 9)
        ``[pose, delta]`` (mm, rad, 1) and its u-derivative.
    offset, doffset : Interval, shape (M, 3)
        The position offset from the nominal path (mm) and its u-derivative.
    """

    q: Interval
    dq: Interval
    offset: Interval
    doffset: Interval


class PathEnclosure:
    """A planned path ``q(u) = [P0 + (P1 - P0) s(u) + [offset(u), 0, 0, 0], Delta(u)]``.

    Parameters
    ----------
    start, goal : array_like, shape (6,)
        ``P0``, ``P1`` (mm, rad).
    delta : Piece or float or array_like
        Delta(u) with 1 column (a scalar Delta, used for z, alpha and beta) or 3; a number or
        3 numbers make a :class:`ConstantPiece`.
    offset : Piece or None
        The position offset (3 columns, mm); None for none.
    nominal : Piece or None
        The nominal poses (6 columns) when they are not the septic from start to goal (a
        task segment through pass-through waypoints).
    """

    def __init__(self, start, goal, delta, offset: Piece | None = None, nominal=None):
        self.start = np.asarray(start, dtype=float).reshape(6)
        self.goal = np.asarray(goal, dtype=float).reshape(6)
        if not (np.all(np.isfinite(self.start)) and np.all(np.isfinite(self.goal))):
            raise InputError("start and goal must be finite")
        self.delta = delta if isinstance(delta, Piece) else ConstantPiece(delta)
        if self.delta.columns not in (1, 3):
            raise InputError("Delta must have 1 or 3 columns")
        if offset is not None and offset.columns != 3:
            raise InputError("the offset must have 3 columns (x, y, z)")
        self.offset = offset
        if nominal is not None and nominal.columns != 6:
            raise InputError("the nominal poses must have 6 columns")
        self.nominal = nominal
        self._span = Interval.point(self.goal) - Interval.point(self.start)

    @property
    def breakpoints(self) -> np.ndarray:
        """Interior breakpoints of the offset and Delta pieces, sorted, shape (n,)."""
        parts = [self.delta.breakpoints]
        if self.offset is not None:
            parts.append(self.offset.breakpoints)
        if self.nominal is not None:
            parts.append(self.nominal.breakpoints)
        return np.unique(np.concatenate(parts))

    @property
    def scalar_delta(self) -> bool:
        """True when Delta is one column (the same value for z, alpha and beta)."""
        return self.delta.columns == 1

    def enclose(self, a, b) -> PathBox:
        """Enclosures of q, dq/du and the offset over each ``[a_i, b_i]``.

        Parameters
        ----------
        a, b : array_like, shape (M,)
            ``0 <= a <= b <= 1``; ``a == b`` gives the enclosure of one point.
        """
        a, b = _check_u(a, b)
        m = len(a)
        if self.nominal is not None:
            pose, dpose = self.nominal.enclose(a, b)
        else:
            s, ds = septic_enclosure(a, b)
            pose = self._span[None, :] * s.expand() + self.start[None, :]
            dpose = self._span[None, :] * ds.expand()
        if self.offset is not None:
            off, doff = self.offset.enclose(a, b)
        else:
            z = np.zeros((m, 3))
            off, doff = Interval.point(z), Interval.point(z)
        pad = np.zeros((m, 3))
        pose = pose + Interval(np.hstack([off.lo, pad]), np.hstack([off.hi, pad]))
        dpose = dpose + Interval(np.hstack([doff.lo, pad]), np.hstack([doff.hi, pad]))
        dv, dd = self.delta.enclose(a, b)
        if dv.shape[1] == 1:
            dv = dv.broadcast_to((m, 3))
            dd = dd.broadcast_to((m, 3))
        q = Interval(np.hstack([pose.lo, dv.lo]), np.hstack([pose.hi, dv.hi]))
        dq = Interval(np.hstack([dpose.lo, dd.lo]), np.hstack([dpose.hi, dd.hi]))
        return PathBox(q=q, dq=dq, offset=off, doffset=doff)
