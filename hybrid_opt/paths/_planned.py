"""The planned path: samples of a planner and the continuous curve between them, and the
paths that depart from the nominal one by an offset."""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from hybrid_opt.paths._waypoints import nominal_of

if TYPE_CHECKING:
    from hybrid_opt.paths._enclosure import PathEnclosure
    from hybrid_opt.problem import Problem

__all__ = ["PlannedPath", "offset_path", "rebuildable"]


@dataclass(frozen=True)
class PlannedPath:
    """A path as a planner defines it: samples and the continuous curve between them.

    Attributes
    ----------
    method : str
    u : np.ndarray, shape (N,)
        Planning samples in [0, 1].
    poses : np.ndarray, shape (N, 6)
        End-effector poses at the samples, mm and rad.
    deltas : np.ndarray, shape (N, 3)
        Split factor (z, alpha, beta) at the samples.
    curve : callable
        ``curve(u) -> (poses (M, 6), deltas (M, 3))`` for any u in [0, 1]: the planner's own
        interpolation, which certification samples densely.
    derivatives : callable or None
        ``derivatives(u) -> (q, dq/du, d2q/du2)``, each (M, 9) with ``q = [pose, delta]``
        (mm, rad, 1), for paths that are twice differentiable in u; None for a path that is
        not (the greedy one, linear between samples). ``derivatives(u, 3)`` adds
        ``d3q/du3`` for the jerk stage (:mod:`hybrid_opt.timing._jerk`).
    enclosure : PathEnclosure or None
        The same curve as polynomial pieces (:mod:`hybrid_opt.paths._enclosure`), which
        certification's interval proof bounds over every interval of u; a path without one
        cannot be certified.
    recipe : tuple or None
        ``(builder, args, kwargs)``: the call that built this path (set by the builders
        marked :func:`rebuildable`). A path pickles as that call, since its curve is a
        closure; one without a recipe does not pickle.
    """

    method: str
    u: np.ndarray
    poses: np.ndarray
    deltas: np.ndarray
    curve: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]] = field(repr=False)
    derivatives: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]] | None = field(
        default=None, repr=False
    )
    enclosure: PathEnclosure | None = field(default=None, repr=False)
    recipe: tuple[Callable[..., PlannedPath], tuple, dict[str, Any]] | None = field(
        default=None, repr=False, compare=False
    )

    def __reduce__(self):
        if self.recipe is None:
            raise TypeError(
                f"the {self.method} path cannot be pickled: it was not built by a rebuildable "
                "builder (its curve is a closure)"
            )
        builder, args, kwargs = self.recipe
        return _rebuild, (builder, args, kwargs)


def _rebuild(builder, args, kwargs) -> PlannedPath:
    return builder(*args, **kwargs)


def rebuildable(builder: Callable[..., PlannedPath]) -> Callable[..., PlannedPath]:
    """Mark a module-level function that builds a :class:`PlannedPath` from picklable
    arguments: the paths it returns carry the call as their ``recipe``, so they pickle (to a
    forked child's parent, a Dask client) and unpickle as the same call, bitwise the same
    path."""

    @functools.wraps(builder)
    def build(*args, **kwargs) -> PlannedPath:
        path = builder(*args, **kwargs)
        # copies of the arrays: a caller that changes its array later (the greedy walker's
        # offsets) must not change the path the recipe rebuilds
        args = tuple(a.copy() if isinstance(a, np.ndarray) else a for a in args)
        kwargs = {k: v.copy() if isinstance(v, np.ndarray) else v for k, v in kwargs.items()}
        return dataclasses.replace(path, recipe=(build, args, kwargs))

    return build


def offset_path(
    problem: Problem,
    method: str,
    u,
    offset,
    delta,
    differentiable: bool = True,
    enclosure: PathEnclosure | None = None,
) -> PlannedPath:
    """A path that departs from the nominal septic path by a position offset, orientation
    nominal, with a split factor along it.

    Parameters
    ----------
    problem : Problem
    method : str
    u : np.ndarray, shape (N,)
        Planning samples.
    offset, delta : callable
        ``offset(u, k)`` -> (M, 3) mm and ``delta(u, k)`` -> (M, 3): the k-th u-derivative
        (k = 0, and 1, 2 when ``differentiable``).
    enclosure : PathEnclosure, optional
        The same offset and Delta as polynomial pieces, for the interval proof.
    """
    u = np.asarray(u, dtype=float)

    def curve(uu):
        uu = np.asarray(uu, dtype=float)
        poses = nominal_of(problem).poses(uu)
        poses[:, :3] += offset(uu, 0)
        return poses, delta(uu, 0)

    def derivatives(uu, order: int = 2):
        # order 3 (the jerk stage) adds d3q/du3: offset(u, 3), delta(u, 3)
        uu = np.asarray(uu, dtype=float)
        poses, deltas = curve(uu)
        out = [np.hstack([poses, deltas])]
        for k in range(1, order + 1):
            dp = nominal_of(problem).poses(uu, k)
            dp[:, :3] += offset(uu, k)
            out.append(np.hstack([dp, delta(uu, k)]))
        return tuple(out)

    poses, deltas = curve(u)
    return PlannedPath(
        method, u, poses, deltas, curve, derivatives if differentiable else None, enclosure
    )
