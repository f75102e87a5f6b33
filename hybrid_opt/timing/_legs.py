"""Legs along a path and their derivatives in s = u (mm per unit of s to the power 0..3).

The leg cache (:class:`_LegCache`) evaluates ``l``, ``dl/ds`` and ``d2l/ds2`` through the
model (:meth:`Robot.leg_derivatives`) once per point of the path, shared by TOPP-RA's grid,
the dense check and the control periods; :func:`path_bounds` gives the two reference
durations (s) of a path under the speed (mm/s) and acceleration (mm/s^2) limits;
:func:`leg_derivatives3` adds the third derivative, for the jerk stage.
"""

from __future__ import annotations

import weakref
from typing import TYPE_CHECKING

import numpy as np

from hybrid_opt.errors import TimingError

if TYPE_CHECKING:
    from hybrid_opt.kinematics import Robot
    from hybrid_opt.paths import PlannedPath

__all__ = ["DENSE_CHUNK", "SIDE_EPS", "leg_derivatives3", "path_bounds"]

#: points evaluated at once by the dense check (bounds its memory to ~100 MB)
DENSE_CHUNK = 100_000
#: one-sided evaluation of l''' at a node, in s (the path's third derivative may jump there)
SIDE_EPS = 1e-9

_DERIV3: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


class _LegCache:
    """``l``, ``dl/ds`` and ``d2l/ds2`` of a path's legs, each point evaluated once.

    Calling it with path parameters s returns the three arrays (M, 9) at s, evaluating the
    model (:meth:`Robot.leg_derivatives`) only at the values of s it has not seen (exact
    float equality). Its points, sorted, are also the points of the dense check (any point
    of an interval of the time law is a valid check point of that interval's law, see
    :func:`~hybrid_opt.timing._dense._interval_ratios`).
    """

    def __init__(self, robot: Robot, path: PlannedPath):
        self.robot = robot
        self.path = path
        self.s = np.empty(0)
        self.l = np.empty((0, 9))
        self.dl = np.empty((0, 9))
        self.ddl = np.empty((0, 9))
        #: points evaluated (each once)
        self.evaluated = 0

    def __call__(self, s) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s = np.asarray(s, dtype=float).ravel()
        self.add(s)
        idx = np.searchsorted(self.s, s)
        return self.l[idx], self.dl[idx], self.ddl[idx]

    def add(self, s: np.ndarray) -> None:
        """Evaluate the model at the values of s not seen yet."""
        if len(self.s):
            idx = np.minimum(np.searchsorted(self.s, s), len(self.s) - 1)
            s = s[self.s[idx] != s]
        new = np.unique(s)
        if not len(new):
            return
        m = len(self.s) + len(new)
        at = np.searchsorted(self.s, new) + np.arange(len(new))  # the new points' places
        keep = np.ones(m, dtype=bool)
        keep[at] = False
        merged = []
        for old in (self.l, self.dl, self.ddl):
            arr = np.empty((m, 9))
            arr[keep] = old
            merged.append(arr)
        for c in range(0, len(new), DENSE_CHUNK):  # evaluated in chunks (memory)
            part = self.robot.leg_derivatives(*self.path.derivatives(new[c : c + DENSE_CHUNK]))
            for arr, values in zip(merged, part, strict=True):
                arr[at[c : c + DENSE_CHUNK]] = values
        s_all = np.empty(m)
        s_all[keep] = self.s
        s_all[at] = new
        self.s = s_all
        self.l, self.dl, self.ddl = merged
        self.evaluated += len(new)


def path_bounds(
    robot: Robot, path: PlannedPath, v_max, a_max, n: int = 2001
) -> tuple[float, float]:
    """The naive duration (u = t / T) and the speed-limit lower bound, s."""
    u = np.linspace(0.0, 1.0, n)
    _, dl, ddl = robot.leg_derivatives(*path.derivatives(u))
    return _bounds(u, dl, ddl, v_max, a_max)


def _bounds(u, dl, ddl, v_max, a_max) -> tuple[float, float]:
    naive = max(float(np.max(np.abs(dl) / v_max)), float(np.sqrt(np.max(np.abs(ddl) / a_max))))
    rate = np.max(np.abs(dl) / v_max, axis=1)
    lower = float(np.sum(0.5 * (rate[1:] + rate[:-1]) * np.diff(u)))
    return naive, lower


def leg_derivatives3(robot: Robot, path: PlannedPath, s) -> tuple[np.ndarray, ...]:
    """Legs along a path and their first three derivatives in s = u.

    Parameters
    ----------
    robot : Robot
    path : PlannedPath
        With ``derivatives(u, 3)`` (see :func:`hybrid_opt.paths.offset_path`).
    s : array_like, shape (M,)
        In [0, 1].

    Returns
    -------
    l, dl, ddl, dddl : np.ndarray, shape (M, 9)
        mm, mm, mm, mm (per unit of s to the power 0..3).

    Raises
    ------
    TimingError
        The path has no third derivative in u.
    """
    fn = _DERIV3.get(robot)
    if fn is None:
        from hybrid_opt.kinematics import leg_derivatives3_function

        fn = _DERIV3.setdefault(robot, leg_derivatives3_function(robot.geometry))
    if path.derivatives is None:
        raise TimingError(f"the {path.method} path has no third derivative in u")
    try:
        q = path.derivatives(np.clip(np.asarray(s, dtype=float), 0.0, 1.0), 3)
    except (TypeError, ValueError) as exc:
        raise TimingError(
            f"the {path.method} path has no third derivative in u ({exc}): no jerk limit can be "
            "applied to it"
        ) from None
    out = fn(*(np.asarray(x, float).T for x in q))
    return tuple(np.asarray(o).T for o in out)


def _one_sided_derivatives(robot: Robot, path: PlannedPath, nodes: np.ndarray):
    """l', l'' at the nodes and l''' just after and just before each (N + 1, 9), mm."""
    _, dl, ddl, _ = leg_derivatives3(robot, path, nodes)
    right = leg_derivatives3(robot, path, np.minimum(nodes + SIDE_EPS, 1.0))[3]
    left = leg_derivatives3(robot, path, np.maximum(nodes - SIDE_EPS, 0.0))[3]
    return dl, ddl, right, left
