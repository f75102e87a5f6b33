"""The proof, in interval arithmetic, that a path is singularity-free for every u of [0, 1]
(not only at samples), and the account of where it is not.

:func:`prove_path`
    For each interval U of u, with midpoint m and radius r, every quantity g (a leg in mm, a
    determinant, an offset component in mm) is bounded by the centred (mean-value) form
    ``g(U) within g(m) + g'(U) [-r, r]``: ``g(m)`` is evaluated in interval arithmetic at the
    point (rounding included), ``g'(U)`` by the interval dual over the box ``(q(U), q'(U))``,
    and the result is intersected with the plain interval evaluation over the box (the
    dual's value part). Intervals whose lower bounds are not all >= 0 are bisected, all of one
    depth at once (two bisection levels per vectorised step), up to ``max_depth`` levels. An
    interval whose midpoint is *proven* to break the condition (the upper bound of a margin
    there < 0) is a proven violation, not merely unproven.

The margins are those of :mod:`hybrid_opt.certify._margins`; their bounds over a batch of
intervals come from :mod:`hybrid_opt.certify._path_bounds`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from hybrid_opt.certify._condition import joint_label, pair_label, part_name
from hybrid_opt.certify._joint_rows import angle_reserve, cos_limits
from hybrid_opt.certify._margins import _HEX, _OFF, _TRI, _Limits, _row_name
from hybrid_opt.certify._path_bounds import _broken_mid, _evaluate_path, _failing
from hybrid_opt.errors import InputError
from hybrid_opt.kinematics import check_float_environment, down
from hybrid_opt.paths import PathEnclosure

__all__ = ["PathProof", "UnprovenSpot", "prove_path"]


@dataclass(frozen=True)
class UnprovenSpot:
    """A part of the path where the condition is not proven.

    Attributes
    ----------
    u_lo, u_hi : float
        The interval of u (a run of adjacent unproven intervals).
    measure : str
        One of :data:`~hybrid_opt.certify._margins.MEASURES`.
    leg : int or None
        Leg 1..9 for a stroke or force measure; joint 1..18 for ``joint_angle``, pair 1..18
        for ``clearance`` (the orders of :data:`~hybrid_opt.kinematics.JOINT_NAMES` and
        :data:`~hybrid_opt.kinematics.PAIRS`).
    lower_bound : float
        The smallest proven lower bound of the margin on the run (mm or ratio; < 0, or a
        ratio not proven positive).
    violated : bool
        True when the condition is *proven broken* at ``u_violated`` (an upper bound of the
        margin there < 0): not merely unproven.
    u_violated : float or None
    upper_bound : float or None
        At ``u_violated`` (the worst point found), the upper bound of the margin (< 0).
    points : int
        For a violation, the number of points of the run proven broken.
    """

    u_lo: float
    u_hi: float
    measure: str
    leg: int | None
    lower_bound: float
    violated: bool = False
    u_violated: float | None = None
    upper_bound: float | None = None
    points: int = 0

    def what(self) -> str:
        """``leg 3 stroke (lower limit)``, ``det_hex_ratio``, ``offset``..."""
        if self.measure == "stroke_min":
            return f"leg {self.leg} stroke (lower limit)"
        if self.measure == "stroke_max":
            return f"leg {self.leg} stroke (upper limit)"
        if self.measure == "force":
            return f"leg {self.leg} force (N)"
        if self.measure == "joint_angle":
            return f"{joint_label(self.leg)} angle (cos theta - cos max_angle)"
        if self.measure == "clearance":
            return f"{pair_label(self.leg)} clearance (mm)"
        return self.measure

    def describe(self) -> str:
        """``violated at u = 0.4153: leg 3 stroke (lower limit), margin <= -0.0008`` or
        ``unproven: leg 3 stroke (lower limit) on u in [0.4100, 0.4200] (lower bound ...)``."""
        if self.violated:
            where = (
                f" (proven at {self.points} points of u in [{self.u_lo:.4f}, {self.u_hi:.4f}])"
                if self.points > 1
                else ""
            )
            return (
                f"violated at u = {self.u_violated:.6g}: {self.what()}, margin <= "
                f"{self.upper_bound:.4g}{where}"
            )
        return (
            f"unproven: {self.what()} on u in [{self.u_lo:.4f}, {self.u_hi:.4f}] "
            f"(lower bound {self.lower_bound:.4g})"
        )

    def to_dict(self) -> dict:
        return {
            "u_lo": self.u_lo,
            "u_hi": self.u_hi,
            "measure": self.measure,
            "leg": self.leg,
            **part_name(self.measure, self.leg),
            "lower_bound": self.lower_bound,
            "violated": self.violated,
            "u_violated": self.u_violated,
            "upper_bound": self.upper_bound,
            "points": self.points,
        }


@dataclass(frozen=True)
class PathProof:
    """The outcome of :func:`prove_path`.

    Attributes
    ----------
    proven : bool
        True only if every margin is proven >= 0 (and both ratios > 0) for every u of
        ``u_range``.
    intervals : int
        Intervals of u in the final cover: the starting ones (``u_edges`` cut at the pieces'
        breakpoints) plus one per bisection.
    bisections : int
        Bisections done (an interval cut into quarters counts 3), so ``intervals`` is the
        number of starting intervals plus ``bisections``.
    time_s : float
        Wall time of the proof, s.
    min_lower_bound : dict
        ``stroke`` (mm), ``det_hex_ratio``, ``det_tri_ratio``, ``offset`` (mm): the smallest
        proven lower bound of each margin over the cover (>= 0 when proven); never above the
        true minimum of the margin. ``stroke`` is over the nine legs and both limits. Where
        their data are given: ``force`` (N, the least reserve of a leg's static force to its
        cap), ``joint_angle`` (rad, the least reserve of a joint's tilt to its limit) and
        ``clearance`` (mm, the least reserve of a pair's axis distance over the legs'
        diameter plus ``margins.clearance``).
    unproven : tuple of UnprovenSpot
        Violations first, then unproven runs, in order of u.
    u_range : tuple of float
        The part of [0, 1] the proof covers.
    max_depth : int
        The bisection depth reached.
    """

    proven: bool
    intervals: int
    bisections: int
    time_s: float
    min_lower_bound: dict
    unproven: tuple = ()
    u_range: tuple = (0.0, 1.0)
    max_depth: int = 0

    @property
    def violated(self) -> bool:
        """True when a point of the path is proven to break the condition."""
        return any(s.violated for s in self.unproven)

    def reason(self, limit: int = 3) -> str:
        """Empty when proven; otherwise the first spots, e.g. ``unproven: leg 3 stroke ...``."""
        if self.proven:
            return ""
        parts = [s.describe() for s in self.unproven[:limit]]
        more = len(self.unproven) - limit
        if more > 0:
            parts.append(f"and {more} more")
        return "; ".join(parts)

    def to_dict(self, method: str = "interval_mean_value") -> dict:
        """The ``certificate`` mapping of ``summary.json`` (docs/model.md)."""
        return {
            "method": method,
            "proven": self.proven,
            "intervals": self.intervals,
            "bisections": self.bisections,
            "time_s": self.time_s,
            "min_lower_bound": dict(self.min_lower_bound),
            "unproven": [s.to_dict() for s in self.unproven[:20]],
        }


def _check_edges(u_edges) -> np.ndarray:
    e = np.asarray(u_edges, dtype=float)
    if e.ndim != 1 or len(e) < 2 or not np.all(np.diff(e) > 0):
        raise InputError("u_edges must be increasing, shape (K + 1,), K >= 1")
    if e[0] < 0.0 or e[-1] > 1.0:
        raise InputError("u_edges must lie in [0, 1]")
    return e


def prove_path(
    robot,
    path: PathEnclosure,
    u_edges,
    *,
    lo_legs,
    hi_legs,
    eps_hex: float,
    eps_tri: float,
    max_offset: float = np.inf,
    force_caps=None,
    load=None,
    joint_limits=None,
    clearance=None,
    max_depth: int = 12,
    probe_points: int = 9,
) -> PathProof:
    """Prove a path singularity-free for every u in ``[u_edges[0], u_edges[-1]]``.

    Parameters
    ----------
    robot : Robot-like
        ``geometry``, ``det_hex_home``, ``det_tri_home``.
    path : PathEnclosure
        The path (nominal start/goal, offset piece, Delta piece).
    u_edges : array_like, shape (K + 1,)
        Increasing edges of the K starting intervals, e.g. ``np.linspace(0, 1, 1001)`` (10
        per sample interval of 101 samples). The breakpoints of the path's pieces are added,
        so that each interval lies within one polynomial piece (the mean-value form needs a
        smooth function on the interval).
    lo_legs, hi_legs : array_like, shape (9,) or float
        Leg limits with the stroke margin applied, mm: ``leg_min + stroke``, ``leg_max -
        stroke``.
    eps_hex, eps_tri : float
        Margins of ``det_hex_ratio`` and ``det_tri_ratio``.
    max_offset : float
        Bound of ``|offset|``, mm (``inf``: none).
    force_caps : array_like, shape (9,), optional
        ``(1 - margins.force) f_max``, N: the static leg forces under ``load`` are proven
        within ``[-cap, cap]`` too (rows ``force``); None: no force condition.
    load : Load, optional
        The load of the force condition (with ``force_caps``).
    joint_limits : array_like, shape (18,), optional
        The joints' tilt limits, rad (rows ``joint_angle``); None: no joint condition.
    clearance : float, optional
        The least axis distance of two legs of one mechanism, mm (diameter plus
        ``margins.clearance``; rows ``clearance``); None: no clearance condition.
    max_depth : int
        Bisection levels of a starting interval at most (its parts shrink to
        ``2**-max_depth`` of it); two levels are done per vectorised step.
    probe_points : int
        Points of each interval left unproven at which the condition is evaluated (in
        interval arithmetic) to tell a proven violation from a failure to prove.

    Returns
    -------
    PathProof
    """
    t0 = time.perf_counter()
    check_float_environment()
    limits = _Limits.make(
        lo_legs, hi_legs, eps_hex, eps_tri, max_offset, force_caps, load, joint_limits, clearance
    )
    edges = _check_edges(u_edges)
    # cut at the pieces' breakpoints: every interval within one polynomial piece
    bp = path.breakpoints
    bp = bp[(bp > edges[0]) & (bp < edges[-1])]
    if len(bp):
        edges = np.union1d(edges, bp)
    a, b = edges[:-1].copy(), edges[1:].copy()
    leaves_a, leaves_b, leaves_lower, leaves_fail, leaves_broken, leaves_mid = (
        [],
        [],
        [],
        [],
        [],
        [],
    )
    bisections = 0
    depth = 0
    parent = np.full(len(a), -np.inf)  # each interval's parent's worst failing bound
    while len(a):
        batch = _evaluate_path(robot, path, limits, a, b)
        fail = _failing(batch)
        broken = _broken_mid(batch)
        unproven = fail.any(axis=0)
        stop = ~unproven | broken.any(axis=0) | (depth >= max_depth)
        mid = batch.mid
        stop |= (mid <= a) | (mid >= b)  # cannot be split further
        worst = _worst_failing(batch.lower, fail)
        stop |= _stalled(worst, parent)
        lower = batch.lower.copy()
        # a ratio row whose ratio is not proven > 0 has no lower bound >= 0 to report
        lower[_HEX] = np.where(batch.rh_lo > 0.0, lower[_HEX], np.minimum(lower[_HEX], 0.0))
        lower[_TRI] = np.where(batch.rt_lo > 0.0, lower[_TRI], np.minimum(lower[_TRI], 0.0))
        leaves_a.append(a[stop])
        leaves_b.append(b[stop])
        leaves_lower.append(lower[:, stop])
        leaves_fail.append(fail[:, stop])
        leaves_broken.append(broken[:, stop])
        leaves_mid.append(mid[stop])
        go = ~stop
        if not go.any():
            break
        # cut each interval left into 4 (two bisection levels in one vectorised step: the
        # fixed cost of an evaluation is paid half as often) or, for the last level, into 2
        levels = 2 if max_depth - depth >= 2 else 1
        a, b = _cut(a[go], b[go], mid[go], levels)
        parent = np.tile(worst[go], 2**levels)  # _cut's order: the parts block by block
        bisections += int(np.count_nonzero(go)) * (2**levels - 1)
        depth += levels
    la = np.concatenate(leaves_a)
    lb = np.concatenate(leaves_b)
    lower = np.concatenate(leaves_lower, axis=1)
    fail = np.concatenate(leaves_fail, axis=1)
    broken = np.concatenate(leaves_broken, axis=1)
    lmid = np.concatenate(leaves_mid)
    order = np.argsort(la, kind="stable")
    la, lb, lower, fail, broken, lmid = (
        la[order],
        lb[order],
        lower[:, order],
        fail[:, order],
        broken[:, order],
        lmid[order],
    )
    lower = np.where(np.isnan(lower), -np.inf, lower)
    unproven_leaf = fail.any(axis=0)
    spots = _spots(robot, path, limits, la, lb, lower, fail, broken, lmid, probe_points)
    stroke = float(np.min(lower[:18]))
    mlb = {
        "stroke": stroke,
        "det_hex_ratio": float(np.min(lower[_HEX])),
        "det_tri_ratio": float(np.min(lower[_TRI])),
        "offset": float(np.min(lower[_OFF])),
    }
    mlb.update(_group_bounds(lower, limits))
    return PathProof(
        proven=not bool(unproven_leaf.any()),
        intervals=len(la),
        bisections=bisections,
        time_s=time.perf_counter() - t0,
        min_lower_bound=mlb,
        unproven=tuple(spots),
        u_range=(float(edges[0]), float(edges[-1])),
        max_depth=depth,
    )


#: an interval whose failing margins are within this of 0 (in their units: mm, N, ratios)
#: and whose bound its parent's bisection did not raise is left unproven, not bisected on:
#: a margin that is exactly 0 along a stretch (a pair's distance set by two fixed joints, a
#: limit set to a constant value) cannot be proven by rounding more finely, and bisecting
#: it to the last level costs thousands of evaluations per interval
STALL_BAND = 1e-6


def _worst_failing(lower: np.ndarray, fail: np.ndarray) -> np.ndarray:
    """The smallest lower bound of each interval's failing rows (inf where none fails;
    -inf for a nan bound)."""
    vals = np.where(np.isnan(lower), -np.inf, lower)
    return np.min(np.where(fail, vals, np.inf), axis=0)


def _stalled(worst: np.ndarray, parent: np.ndarray) -> np.ndarray:
    """Intervals failing only within :data:`STALL_BAND` of 0 whose bound improved on their
    parent's by less than a millionth of it."""
    gain = worst - parent
    with np.errstate(invalid="ignore"):
        return (
            np.isfinite(parent)
            & (worst < 0.0)
            & (worst > -STALL_BAND)
            & (gain <= np.maximum(1e-15, 1e-6 * np.abs(parent)))
        )


def _group_bounds(lower: np.ndarray, limits: _Limits) -> dict:
    """``min_lower_bound``'s entries of the optional rows: ``force`` (N), ``joint_angle``
    (rad: the cosine margins turned into angles, per joint, rounded outward) and
    ``clearance`` (mm)."""
    out = {}
    for measure, first in limits.groups().items():
        rows = lower[first : first + 18]
        if measure == "joint_angle":
            cos_lo = down(np.min(rows, axis=1) + cos_limits(limits.joint_limits))
            out[measure] = float(np.min(angle_reserve(cos_lo, limits.joint_limits)))
        else:
            out[measure] = float(np.min(rows))
    return out


def _cut(a: np.ndarray, b: np.ndarray, mid: np.ndarray, levels: int):
    """Bisect intervals [a, mid, b] once (``levels = 1``) or twice (into quarters)."""
    if levels == 1:
        return np.concatenate([a, mid]), np.concatenate([mid, b])
    q1 = np.minimum(np.maximum(0.5 * a + 0.5 * mid, a), mid)
    q3 = np.minimum(np.maximum(0.5 * mid + 0.5 * b, mid), b)
    return np.concatenate([a, q1, mid, q3]), np.concatenate([q1, mid, q3, b])


def _runs(idx: np.ndarray, la: np.ndarray, lb: np.ndarray) -> list[np.ndarray]:
    """Split sorted leaf indices into runs of adjacent leaves (one's end is the next's start)."""
    if len(idx) == 0:
        return []
    cut = np.flatnonzero(la[idx[1:]] != lb[idx[:-1]]) + 1
    return np.split(idx, cut)


def _spots(robot, path, limits, la, lb, lower, fail, broken, lmid, probe_points):
    """Proven violations and unproven runs from the leaves (sorted by u)."""
    bad = np.flatnonzero(fail.any(axis=0))
    if len(bad) == 0:
        return []
    n_rows = fail.shape[0]
    # where each leaf is proven broken: its midpoint (probed during the bisection) or, for
    # the others, one of ``probe_points`` points probed now
    viol_u = np.full(len(la), np.nan)
    viol_rows = np.zeros((n_rows, len(la)), dtype=bool)
    at_mid = bad[broken[:, bad].any(axis=0)]
    viol_u[at_mid] = lmid[at_mid]
    viol_rows[:, at_mid] = broken[:, at_mid]
    todo = bad[~broken[:, bad].any(axis=0)][:2000]
    if len(todo) and probe_points > 0:
        t = np.linspace(0.0, 1.0, probe_points)
        pts = la[todo, None] + (lb[todo] - la[todo])[:, None] * t[None, :]
        pts = np.clip(pts, la[todo, None], lb[todo, None]).ravel()
        owner = np.repeat(todo, probe_points)
        br = _broken_mid(_evaluate_path(robot, path, limits, pts, pts))
        for j in np.flatnonzero(br.any(axis=0))[::-1]:  # the first hit of a leaf wins
            viol_u[owner[j]] = pts[j]
            viol_rows[:, owner[j]] = br[:, j]
    violated = np.flatnonzero(~np.isnan(viol_u))
    upper = np.full((n_rows, len(la)), np.nan)
    if len(violated):
        pts = viol_u[violated]
        upper[:, violated] = _evaluate_path(robot, path, limits, pts, pts).upper_mid

    def runs_of(mask, extra=None) -> list[UnprovenSpot]:
        """One spot per run of adjacent leaves of each row's ``mask``; ``extra(row, run)``:
        the violated spot's own fields."""
        out = []
        for row in range(n_rows):
            measure, leg = _row_name(row, limits)
            for run in _runs(np.flatnonzero(mask[row]), la, lb):
                out.append(
                    UnprovenSpot(
                        float(la[run[0]]),
                        float(lb[run[-1]]),
                        measure,
                        leg,
                        float(np.min(lower[row, run])),
                        **(extra(row, run) if extra else {}),
                    )
                )
        return out

    def proven_broken(row, run) -> dict:
        worst = run[np.argmin(upper[row, run])]
        return {
            "violated": True,
            "u_violated": float(viol_u[worst]),
            "upper_bound": float(upper[row, worst]),
            "points": len(run),
        }

    spots = runs_of(viol_rows, proven_broken)
    # runs of adjacent unproven leaves per failing row, leaves proven broken left out
    runs = runs_of(fail & np.isnan(viol_u)[None, :])
    spots.sort(key=lambda s: (s.u_lo, s.measure, s.leg or 0))
    runs.sort(key=lambda s: (s.u_lo, s.measure, s.leg or 0))
    return spots + runs
