"""The singularity-free condition (paper eq. 14 with margins) on batches of poses.

A pose split by Delta is *singularity-free* for a problem when every leg is within its stroke
limits less the stroke margin, ``det_hex_ratio >= margins.det_hex_ratio``,
``det_tri_ratio >= margins.det_tri_ratio``, both ratios keep home's positive sign (which the
margins imply unless a margin is 0) and, where the robot has force limits, every leg's static
force under the problem's load within ``(1 - margins.force) f_max`` (N). :func:`check_poses`
evaluates the condition and says, for each broken pose, which leg or measure breaks it and by
how much.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from hybrid_opt.kinematics import (
    DELTA_SLACK,
    JOINT_LEGS,
    JOINT_NAMES,
    PAIRS,
    as_deltas,
    as_poses,
    joint_angles_batch,
    leg_forces_batch,
    legs_and_ratios,
    pair_distances_batch,
)
from hybrid_opt.problem import require_problem

if TYPE_CHECKING:
    from hybrid_opt.problem import Problem


@dataclass(frozen=True)
class Violation:
    """One broken part of the singularity-free condition over a run of u.

    Attributes
    ----------
    measure : str
        ``"stroke_min"``, ``"stroke_max"``, ``"det_hex_ratio"``, ``"det_tri_ratio"``,
        ``"delta_min"`` / ``"delta_max"`` (the split factor outside ``delta_bounds``),
        ``"offset"`` (position offset from the nominal path above ``detour.max_offset``),
        ``"force"`` (a leg's static force, N, magnitude above its limit), ``"joint_angle"``
        (a joint's tilt from its home direction, rad, above its limit) or ``"clearance"``
        (two legs' axis distance less their diameter, mm, below ``margins.clearance``).
    leg : int or None
        Leg 1..9 for a stroke or force violation; the joint 1..18 (in the order of
        :data:`~hybrid_opt.kinematics.JOINT_NAMES`) for a joint angle, the pair 1..18 (in
        the order of :data:`~hybrid_opt.kinematics.PAIRS`) for a clearance.
    u_from, u_to : float
        The run of u where it is broken (the worst of the run at ``u_worst``).
    u_worst : float
    value, limit : float
        The worst value (mm for legs and clearances, rad for joint angles, dimensionless
        for ratios) and the limit it breaks.
    """

    measure: str
    leg: int | None
    u_from: float
    u_to: float
    u_worst: float
    value: float
    limit: float

    def describe(self, where: bool = True) -> str:
        """A one-line account, e.g. ``leg 6 above its stroke limit (326.9 > 326.11 mm) for u
        in [0.69, 1.00] (worst at u = 1.00)``; ``where=False`` leaves out the u part."""
        span = (
            f"at u = {self.u_from:.3f}"
            if self.u_from == self.u_to
            else f"for u in [{self.u_from:.3f}, {self.u_to:.3f}]"
        )
        if self.measure == "stroke_max":
            what = f"leg {self.leg} above its stroke limit ({self.value:.3f} > {self.limit:.3f} mm)"
        elif self.measure == "stroke_min":
            what = f"leg {self.leg} below its stroke limit ({self.value:.3f} < {self.limit:.3f} mm)"
        elif self.measure == "force":
            size = f"|f| {self.value:.3f} > {self.limit:.3f} N"
            what = f"leg {self.leg} force above its limit ({size})"
        elif self.measure == "joint_angle":
            what = (
                f"{joint_label(self.leg)} at {np.rad2deg(self.value):.1f} deg > "
                f"{np.rad2deg(self.limit):.4g}"
            )
        elif self.measure == "clearance":
            what = f"{pair_label(self.leg)} clearance {self.value:.3f} mm < {self.limit:.4g}"
        elif self.measure == "offset":
            what = (
                f"offset from the nominal path above detour.max_offset ({self.value:.3f} > "
                f"{self.limit:.3f} mm)"
            )
        elif self.measure in ("delta_max", "delta_min"):
            side = "above" if self.measure == "delta_max" else "below"
            what = f"Delta {side} delta_bounds ({self.value:.4f} vs {self.limit:.4f})"
        elif self.limit == 0.0 and self.value <= 0.0:
            what = f"{self.measure} not positive ({self.value:.4g}): home's sign is lost"
        else:
            what = f"{self.measure} below its margin ({self.value:.4f} < {self.limit:.4f})"
        if not where:
            return what
        return f"{what} {span} (worst at u = {self.u_worst:.3f})"

    def to_dict(self) -> dict:
        return {
            "measure": self.measure,
            "leg": self.leg,
            **part_name(self.measure, self.leg),
            "u_from": self.u_from,
            "u_to": self.u_to,
            "u_worst": self.u_worst,
            "value": self.value,
            "limit": self.limit,
        }


def joint_label(joint: int) -> str:
    """``joint 3 (hexapod platform)``: joint 1..18 of :data:`~hybrid_opt.kinematics.JOINT_NAMES`
    by its leg and its set."""
    name = JOINT_NAMES[joint - 1]
    return f"joint {JOINT_LEGS[joint - 1]} ({name.rsplit(' ', 1)[0]})"


def pair_label(pair: int) -> str:
    """``legs 2-3``: pair 1..18 of :data:`~hybrid_opt.kinematics.PAIRS`."""
    a, b = PAIRS[pair - 1]
    return f"legs {a}-{b}"


def part_name(measure: str, index: int | None) -> dict:
    """The named part of a joint or clearance measure for a summary (``{"joint": "hexapod
    platform 3"}``, ``{"pair": "2-3"}``); empty for the other measures."""
    if measure == "joint_angle":
        return {"joint": JOINT_NAMES[index - 1]}
    if measure == "clearance":
        a, b = PAIRS[index - 1]
        return {"pair": f"{a}-{b}"}
    return {}


def violation_runs(
    measure: str, leg, values, limit: float, above: bool, u, inclusive: bool = False
) -> list[Violation]:
    """The runs of consecutive u where ``values`` breaks ``limit`` (``above``: values over it
    break it; otherwise values under it; ``inclusive``: the limit itself breaks it too), each
    with its worst point."""
    if above:
        bad = values >= limit if inclusive else values > limit
    else:
        bad = values <= limit if inclusive else values < limit
    if not np.any(bad):
        return []
    idx = np.flatnonzero(bad)
    out = []
    for run in np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1):
        w = run[np.argmax(values[run]) if above else np.argmin(values[run])]
        out.append(
            Violation(
                measure,
                leg,
                float(u[run[0]]),
                float(u[run[-1]]),
                float(u[w]),
                float(values[w]),
                float(limit),
            )
        )
    return out


@dataclass(frozen=True)
class PoseCheck:
    """The singularity-free condition evaluated on N poses.

    Attributes
    ----------
    legs : np.ndarray, shape (N, 9)
        Leg lengths, mm.
    det_hex_ratio, det_tri_ratio : np.ndarray, shape (N,)
    stroke_margin : np.ndarray, shape (N, 9)
        Distance of each leg to its nearer limit, mm (negative outside).
    ok : np.ndarray of bool, shape (N,)
        True where the pose is singularity-free with the problem's margins and its split
        factor within ``delta_bounds``.
    deltas : np.ndarray, shape (N, 3)
    delta_bounds : tuple of float
        The bounds the split factor must keep (with a rounding slack).
    forces : np.ndarray, shape (N, 9), or None
        Static leg forces under the problem's load, N (compression positive); None when the
        robot has no force limits.
    force_limits : np.ndarray, shape (9,), or None
        ``(1 - margins.force) f_max``, N.
    joint_angles : np.ndarray, shape (N, 18), or None
        The joints' tilts from their home directions, rad (the order of
        :data:`~hybrid_opt.kinematics.JOINT_NAMES`); None when the robot has no joint limits.
    joint_limits : np.ndarray, shape (18,), or None
        rad.
    clearances : np.ndarray, shape (N, 18), or None
        Each pair's axis distance less the leg diameter, mm (the order of
        :data:`~hybrid_opt.kinematics.PAIRS`); None when the robot has no leg diameter.
    clearance_margin : float or None
        ``margins.clearance``, mm: the least clearance allowed.
    """

    legs: np.ndarray
    det_hex_ratio: np.ndarray
    det_tri_ratio: np.ndarray
    stroke_margin: np.ndarray
    ok: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    margin_hex: float
    margin_tri: float
    deltas: np.ndarray
    delta_bounds: tuple[float, float]
    forces: np.ndarray | None = None
    force_limits: np.ndarray | None = None
    joint_angles: np.ndarray | None = None
    joint_limits: np.ndarray | None = None
    clearances: np.ndarray | None = None
    clearance_margin: float | None = None
    diameter: float | None = None  # mm, the legs' (scales the clearance in :meth:`worst`)

    def take(self, index) -> PoseCheck:
        """The check of some of the poses (``index``: a slice or index array)."""
        return dataclasses.replace(
            self,
            legs=self.legs[index],
            det_hex_ratio=self.det_hex_ratio[index],
            det_tri_ratio=self.det_tri_ratio[index],
            stroke_margin=self.stroke_margin[index],
            ok=self.ok[index],
            deltas=self.deltas[index],
            forces=None if self.forces is None else self.forces[index],
            joint_angles=None if self.joint_angles is None else self.joint_angles[index],
            clearances=None if self.clearances is None else self.clearances[index],
        )

    @property
    def all_ok(self) -> bool:
        return bool(np.all(self.ok))

    def violations(self, u: np.ndarray | None = None) -> list[Violation]:
        """Every broken part of the condition, grouped into runs of consecutive u."""
        n = self.legs.shape[0]
        u = np.arange(n, dtype=float) if u is None else np.asarray(u, dtype=float)
        # (measure, leg, values, limit, above the limit is the breach, the limit breaks too)
        tests = [("stroke_max", k + 1, self.legs[:, k], self.hi[k], True, False) for k in range(9)]
        tests += [
            ("stroke_min", k + 1, self.legs[:, k], self.lo[k], False, False) for k in range(9)
        ]
        # both ratios keep home's positive sign: with a zero margin, a zero ratio breaks it
        tests += [
            (
                "det_hex_ratio",
                None,
                self.det_hex_ratio,
                self.margin_hex,
                False,
                self.margin_hex <= 0,
            ),
            (
                "det_tri_ratio",
                None,
                self.det_tri_ratio,
                self.margin_tri,
                False,
                self.margin_tri <= 0,
            ),
        ]
        # the split factor within delta_bounds (a spline between samples can overshoot)
        d_lo, d_hi = self.delta_bounds
        tests += [
            ("delta_max", None, self.deltas.max(axis=1), d_hi, True, False),
            ("delta_min", None, self.deltas.min(axis=1), d_lo, False, False),
        ]
        if self.forces is not None:
            size = self.force_magnitudes()
            tests += [
                ("force", k + 1, size[:, k], self.force_limits[k], True, False) for k in range(9)
            ]
        if self.joint_angles is not None:
            tests += [
                ("joint_angle", k + 1, self.joint_angles[:, k], self.joint_limits[k], True, False)
                for k in range(18)
            ]
        if self.clearances is not None:
            gap = np.where(np.isnan(self.clearances), -np.inf, self.clearances)
            tests += [
                ("clearance", k + 1, gap[:, k], self.clearance_margin, False, False)
                for k in range(18)
            ]
        out: list[Violation] = []
        for measure, leg, values, limit, above, inclusive in tests:
            out += violation_runs(measure, leg, values, limit, above, u, inclusive)
        out.sort(key=lambda v: (v.u_from, v.measure, v.leg or 0))
        return out

    def worst(self, u: np.ndarray | None = None) -> dict:
        """The smallest normalised margin and where it is (u, measure, leg)."""
        n = self.legs.shape[0]
        u = np.arange(n, dtype=float) if u is None else np.asarray(u, dtype=float)
        half = 0.5 * (self.hi - self.lo)
        stroke_n = self.stroke_margin_to_limits() / half
        k = np.unravel_index(np.argmin(stroke_n), stroke_n.shape)
        cand = [
            ("stroke", int(k[1]) + 1, float(stroke_n[k]), int(k[0])),
            (
                "det_hex_ratio",
                None,
                float(np.min(self.det_hex_ratio - self.margin_hex)),
                int(np.argmin(self.det_hex_ratio)),
            ),
            (
                "det_tri_ratio",
                None,
                float(np.min(self.det_tri_ratio - self.margin_tri)),
                int(np.argmin(self.det_tri_ratio)),
            ),
        ]
        if self.forces is not None:
            force_n = 1.0 - self.force_magnitudes() / self.force_limits
            k = np.unravel_index(np.argmin(force_n), force_n.shape)
            cand.append(("force", int(k[1]) + 1, float(force_n[k]), int(k[0])))
        if self.joint_angles is not None:
            joint_n = 1.0 - self.joint_angles / self.joint_limits
            k = np.unravel_index(np.argmin(joint_n), joint_n.shape)
            cand.append(("joint_angle", int(k[1]) + 1, float(joint_n[k]), int(k[0])))
        if self.clearances is not None:
            # the clearance's reserve over its margin, as a fraction of the legs' diameter
            clear_n = (self.clearances - self.clearance_margin) / self.diameter
            k = np.unravel_index(np.argmin(clear_n), clear_n.shape)
            cand.append(("clearance", int(k[1]) + 1, float(clear_n[k]), int(k[0])))
        measure, leg, value, i = min(cand, key=lambda c: c[2])
        return {"u": float(u[i]), "measure": measure, "leg": leg, "normalised_margin": value}

    def force_magnitudes(self) -> np.ndarray:
        """``|f|`` (N, 9), N; a force the model cannot give (nan at a singular pose) is inf."""
        size = np.abs(self.forces)
        return np.where(np.isnan(size), np.inf, size)

    def stroke_margin_to_limits(self) -> np.ndarray:
        """Distance of each leg to its limits *less the stroke margin*, mm (N, 9)."""
        return np.minimum(self.legs - self.lo, self.hi - self.legs)


def check_poses(problem: Problem, poses: np.ndarray, delta) -> PoseCheck:
    """Evaluate the singularity-free condition of a problem on poses (N, 6) split by delta.

    Parameters
    ----------
    problem : Problem
    poses : array_like, shape (N, 6) or (6,)
        mm, rad.
    delta : float or array_like, shape (N,), (N, 3) or (1, 3)
        One split for every pose (a float, which must lie in [0, 1]), or one per pose (a
        path's): a per-pose value outside ``delta_bounds`` is reported as a ``delta_min`` /
        ``delta_max`` violation, not refused.

    Raises
    ------
    InputError
        ``problem`` is not a Problem; poses or delta not real, finite and of one of the
        shapes above (a ragged list of poses); a float delta outside [0, 1].
    """
    require_problem(problem)
    robot = problem.robot
    poses = as_poses(poses)
    one = isinstance(delta, int | float | np.number) or getattr(delta, "ndim", None) == 0
    deltas = as_deltas(delta, poses.shape[0], bounded=one)  # a float is a choice: refused
    # the compiled kernel where the cache has it (numpy otherwise: equal to rounding)
    ev = legs_and_ratios(robot, poses, deltas, any_delta=True)
    d_lo, d_hi = problem.delta_bounds[0] - DELTA_SLACK, problem.delta_bounds[1] + DELTA_SLACK
    lo = robot.leg_min + problem.margins.stroke
    hi = robot.leg_max - problem.margins.stroke
    legs = ev["legs"]
    rh, rt = ev["det_hex_ratio"], ev["det_tri_ratio"]
    ok = (
        np.all(legs >= lo, axis=1)
        & np.all(legs <= hi, axis=1)
        & (rh >= problem.margins.det_hex_ratio)
        & (rt >= problem.margins.det_tri_ratio)
        & (rh > 0)
        & (rt > 0)
        & np.all((deltas >= d_lo) & (deltas <= d_hi), axis=1)
    )
    caps = problem.force_limits
    forces = None
    if caps is not None:
        forces = leg_forces_batch(robot.geometry, poses, deltas, problem.load)
        ok &= np.all(np.abs(forces) <= caps, axis=1)
    angles = None
    if problem.joint_limits is not None:
        angles = joint_angles_batch(robot.geometry, poses, deltas)
        ok &= np.all(angles <= problem.joint_limits, axis=1)
    clear = None
    if robot.leg_diameter is not None:
        clear = pair_distances_batch(robot.geometry, poses, deltas) - robot.leg_diameter
        ok &= np.all(clear >= problem.margins.clearance, axis=1)
    return PoseCheck(
        legs=legs,
        det_hex_ratio=rh,
        det_tri_ratio=rt,
        stroke_margin=robot.stroke_margins(legs),
        ok=ok,
        lo=lo,
        hi=hi,
        margin_hex=problem.margins.det_hex_ratio,
        margin_tri=problem.margins.det_tri_ratio,
        deltas=deltas,
        delta_bounds=(d_lo, d_hi),
        forces=forces,
        force_limits=caps,
        joint_angles=angles,
        joint_limits=problem.joint_limits,
        clearances=clear,
        clearance_margin=None if clear is None else problem.margins.clearance,
        diameter=robot.leg_diameter,
    )
