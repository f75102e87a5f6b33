"""The hybrid robot: geometry, limits and its vectorised kinematics (docs/model.md)."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from hybrid_opt.errors import InputError
from hybrid_opt.kinematics._loads import Body, Load
from hybrid_opt.kinematics._model import Geometry
from hybrid_opt.kinematics._numeric import (
    as_deltas,
    as_poses,
    evaluate_batch,
    joint_angles_batch,
    leg_forces_batch,
    pair_distances_batch,
    split_batch,
)

__all__ = ["Robot", "check_inertia", "degenerate_joints"]

#: relative tolerance of the inertia checks (symmetry, and the eigenvalues' signs), of the
#: matrix's largest entry
_INERTIA_RTOL = 1e-9


def _limits(name: str, value) -> np.ndarray:
    """Nine finite real numbers (mm, mm/s, ...), read-only."""
    raw = np.asarray(value)
    if raw.dtype.kind not in "iuf" or raw.shape != (9,) or not np.all(np.isfinite(raw)):
        raise InputError(f"Robot.{name}: must be 9 finite numbers, got shape {raw.shape}")
    arr = raw.astype(float)
    arr.setflags(write=False)
    return arr


def check_inertia(mass: float, inertia) -> np.ndarray:
    """A body's inertia about its centre of mass, checked: a 3x3 matrix, read-only, kg mm^2.

    Parameters
    ----------
    mass : float
        kg, >= 0.
    inertia : array_like, shape (3,) or (3, 3)
        Three principal moments (a diagonal matrix) or the matrix, body axes, kg mm^2.

    Returns
    -------
    np.ndarray, shape (3, 3)

    Raises
    ------
    ValueError
        Not 3 or 3x3 finite numbers; not symmetric; not positive definite although the body
        has a mass (all zeros, a point mass, is allowed); not positive semi-definite (a
        massless body). The message is one line, without the field's name.
    """
    arr = np.array(inertia, dtype=float)
    if arr.shape == (3,):
        arr = np.diag(arr)
    if arr.shape != (3, 3):
        raise ValueError(f"must be 3 values or a 3x3 matrix, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("must be finite numbers")
    scale = float(np.abs(arr).max())
    if scale > 0.0:
        unit = arr / scale  # eigenvalues of the scaled matrix: no overflow near 1e308
        asym = np.abs(unit - unit.T)
        if asym.max() > _INERTIA_RTOL:
            i, j = np.unravel_index(int(np.argmax(asym)), asym.shape)
            raise ValueError(
                f"must be symmetric, got [{i}][{j}] = {arr[i, j]:g} and [{j}][{i}] = "
                f"{arr[j, i]:g} kg mm^2"
            )
        eig = np.linalg.eigvalsh(0.5 * (unit + unit.T))
        moments = ", ".join(f"{e * scale:.6g}" for e in eig)
        if float(mass) > 0.0 and eig.min() <= _INERTIA_RTOL:
            raise ValueError(
                f"not positive definite (principal moments {moments} kg mm^2): a body with a "
                "mass needs three positive ones, or none (all zeros: a point mass)"
            )
        if eig.min() < -_INERTIA_RTOL:
            raise ValueError(f"not positive semi-definite (principal moments {moments} kg mm^2)")
    arr.setflags(write=False)
    return arr


#: relative tolerance of the joint layout checks (coincident joints, joints on one line), of
#: the layout's size (its largest coordinate, at least 1 mm)
_LAYOUT_RTOL = 1e-9
#: the joint sets that must span a plane, and whether two of their joints may coincide (a
#: hexapod may pair its joints, as a 3-3 platform does; the tripod's three legs may not)
_JOINT_SETS = (
    ("base_joints", True),
    ("platform_joints", True),
    ("lower_joints", False),
    ("upper_joints", False),
)


def degenerate_joints(geometry) -> tuple[str, str] | None:
    """The first joint set of a geometry whose layout no robot can have, and why.

    A set must span a plane (joints all at one point or on one line, such as all on the z
    axis, leave the mechanism singular everywhere); the tripod's joints must be distinct.

    Parameters
    ----------
    geometry : Geometry
        Joint positions (6, 3) and (3, 3), mm, already checked finite.

    Returns
    -------
    tuple of str, or None
        The :class:`~hybrid_opt.kinematics.Geometry` attribute (``lower_joints``) and the
        message; None for a sound layout.
    """
    for name, may_pair in _JOINT_SETS:
        pts = np.asarray(getattr(geometry, name), dtype=float)
        tol = _LAYOUT_RTOL * max(1.0, float(np.abs(pts).max()))
        if not may_pair:
            gaps = np.linalg.norm(pts[:, None, :] - pts[None, :, :], axis=-1)
            gaps[np.eye(len(pts), dtype=bool)] = np.inf
            i, j = np.unravel_index(np.argmin(gaps), gaps.shape)
            if gaps[i, j] <= tol:
                return name, f"joints {i + 1} and {j + 1} are at the same point"
        spread = np.linalg.svd(pts - pts.mean(axis=0), compute_uv=False)
        if spread[1] <= tol:
            return name, (
                "the joints lie on one line (or at one point): they must span a plane, "
                "e.g. a ring {radius, angles_deg}"
            )
    return None


@dataclass(frozen=True, eq=False)
class Robot:
    """A 6-UPU hexapod carrying a 3-leg tripod; nine linear actuators.

    Attributes
    ----------
    name : str
    geometry : Geometry
        Joint positions and heights, mm.
    leg_min, leg_max : np.ndarray, shape (9,)
        Stroke limits of legs 1..9, mm (1-6 hexapod, 7-9 tripod).
    v_max : np.ndarray, shape (9,)
        Actuator speed limits, mm/s.
    a_max : np.ndarray, shape (9,)
        Actuator acceleration limits, mm/s^2.
    j_max : np.ndarray, shape (9,), or None
        Actuator jerk limits, mm/s^3; None (the default) when the robot file sets none.
    f_max : np.ndarray, shape (9,), or None
        Actuator force limits (magnitude of the axial force), N, > 0; None (the default)
        when the robot file sets none (no force condition).
    bodies : tuple of Body
        The rigid bodies the robot moves itself: platform A with the tripod's fixed parts
        (frame ``"A"``) and platform E (frame ``"E"``); empty (the default) when the robot
        file gives none. The legs are massless.
    joint_max_angle : np.ndarray, shape (18,), or None
        Each joint's tilt limit from its home direction, rad, in (0, pi], in the order of
        :data:`~hybrid_opt.kinematics.JOINT_NAMES`; None (the default): no joint condition.
    leg_diameter : float or None
        The legs' diameter, mm (each a cylinder about its axis); None (the default): no
        clearance condition.
    """

    name: str
    geometry: Geometry
    leg_min: np.ndarray
    leg_max: np.ndarray
    v_max: np.ndarray
    a_max: np.ndarray
    j_max: np.ndarray | None = None
    f_max: np.ndarray | None = None
    bodies: tuple[Body, ...] = ()
    joint_max_angle: np.ndarray | None = None
    leg_diameter: float | None = None
    _home: dict = field(default_factory=dict, init=False, repr=False)

    def __post_init__(self):
        # a hand-built robot is checked as a robot file is, and its arrays are frozen (a
        # robot is shared by every problem made from it: a change would reach them all)
        for name in ("leg_min", "leg_max", "v_max", "a_max", "j_max", "f_max"):
            value = getattr(self, name)
            if value is None and name in ("j_max", "f_max"):
                continue
            arr = _limits(name, value)
            if name != "leg_max" and np.any(arr <= 0):
                raise InputError(f"Robot.{name}: must be > 0, got {arr.min():g}")
            object.__setattr__(self, name, arr)
        if np.any(self.leg_min >= self.leg_max):
            raise InputError("Robot.leg_min: must be below leg_max for every leg")
        bodies = self.bodies
        if not isinstance(bodies, tuple | list) or not all(isinstance(b, Body) for b in bodies):
            raise InputError("Robot.bodies: must be a tuple of Body (hybrid_opt.kinematics.Body)")
        for k, body in enumerate(bodies):
            try:
                check_inertia(body.mass, body.inertia)
            except ValueError as exc:
                raise InputError(f"Robot.bodies[{k}].inertia: {exc}") from None
        object.__setattr__(self, "bodies", tuple(bodies))
        if self.joint_max_angle is not None:
            arr = np.array(self.joint_max_angle, dtype=float)
            if arr.shape != (18,) or not np.all((arr > 0) & (arr <= np.pi)):
                raise InputError("Robot.joint_max_angle: must be 18 angles in (0, pi] rad")
            arr.setflags(write=False)
            object.__setattr__(self, "joint_max_angle", arr)
        if self.leg_diameter is not None:
            d = self.leg_diameter
            if isinstance(d, bool) or not isinstance(d, int | float) or not 0 < d < np.inf:
                raise InputError(f"Robot.leg_diameter: must be a number > 0 mm, got {d!r}")
            object.__setattr__(self, "leg_diameter", float(d))
        geo = self.geometry
        for name, rows in (
            ("base_joints", 6),
            ("platform_joints", 6),
            ("lower_joints", 3),
            ("upper_joints", 3),
            ("tool_offset", None),
        ):
            arr = np.array(getattr(geo, name), dtype=float)
            shape = (3,) if rows is None else (rows, 3)
            if arr.shape != shape or not np.all(np.isfinite(arr)):
                raise InputError(f"Robot.geometry.{name}: must be finite, shape {shape}")
            arr.setflags(write=False)
            object.__setattr__(geo, name, arr)
        if (
            not (np.isfinite(geo.h_hex) and np.isfinite(geo.h_tri))
            or min(geo.h_hex, geo.h_tri) <= 0
        ):
            raise InputError("Robot.geometry: home heights must be finite and > 0 mm")
        bad = degenerate_joints(geo)
        if bad is not None:
            raise InputError(f"Robot.geometry.{bad[0]}: {bad[1]}")
        home = evaluate_batch(self.geometry, np.zeros((1, 6)), np.zeros((1, 3)))
        self._home.update(
            legs=home["legs"][0],
            det_hex=float(home["det_hex"][0]),
            det_tri=float(home["det_tri"][0]),
        )

    # --- home -----------------------------------------------------------------------------

    @property
    def home_legs(self) -> np.ndarray:
        """Leg lengths at home, shape (9,), mm."""
        return self._home["legs"].copy()

    @property
    def det_hex_home(self) -> float:
        """``det H`` at home (mm^3); the normaliser of ``det_hex_ratio``."""
        return self._home["det_hex"]

    @property
    def det_tri_home(self) -> float:
        """``det J_T`` at home (mm^2); the normaliser of ``det_tri_ratio``."""
        return self._home["det_tri"]

    # --- batched kinematics ---------------------------------------------------------------

    def evaluate(self, poses, delta=0.5, *, any_delta: bool = False) -> dict[str, np.ndarray]:
        """Legs and both ratios at once.

        Parameters
        ----------
        poses : array_like, shape (N, 6)
            End-effector poses relative to home, mm and rad.
        delta : float or array_like, shape (N,) or (N, 3)
            In [0, 1].
        any_delta : bool
            Evaluate a split factor outside [0, 1] too (certification does, to report a
            curve whose Delta overshoots its bounds as a violation rather than an error).

        Returns
        -------
        dict
            ``legs`` (N, 9) mm, ``det_hex_ratio`` (N,), ``det_tri_ratio`` (N,).
        """
        out = self._batch(poses, delta, "det", bounded=not any_delta)
        return {
            "legs": out["legs"],
            "det_hex_ratio": out["det_hex"] / self.det_hex_home,
            "det_tri_ratio": out["det_tri"] / self.det_tri_home,
        }

    def _batch(self, poses, delta, need: str, bounded: bool = True) -> dict[str, np.ndarray]:
        """Check poses and delta at the boundary, then evaluate (see ``evaluate_batch``).

        Raises
        ------
        InputError
            Poses or delta not real, finite and of a known shape; delta outside [0, 1].
        """
        p = as_poses(poses)
        return evaluate_batch(self.geometry, p, as_deltas(delta, p.shape[0], bounded), need)

    def leg_lengths(self, poses, delta=0.5) -> np.ndarray:
        """The nine leg lengths, shape (N, 9), mm."""
        return self._batch(poses, delta, "")["legs"]

    def leg_forces(self, poses, delta=0.5, load: Load | None = None) -> np.ndarray:
        """The nine static leg forces that hold a load still at each pose.

        Parameters
        ----------
        poses : array_like, shape (N, 6) or (6,)
            End-effector poses relative to home, mm and rad.
        delta : float or array_like, shape (N,) or (N, 3)
            In [0, 1].
        load : Load, optional
            Bodies, gravity (mm/s^2) and external wrench (N, N mm); None means the robot's
            own bodies (:attr:`bodies`) under the default gravity ``[0, 0, -9810]`` and no
            wrench. A problem's load (its payload too) is ``Problem.load``.

        Returns
        -------
        np.ndarray, shape (N, 9)
            Axial force of legs 1..9 (1-6 hexapod, 7-9 tripod), N, positive in compression
            (the leg pushes its joints apart); inf or nan at a singular pose.

        Raises
        ------
        InputError
            Poses or delta not real, finite and of a known shape; delta outside [0, 1];
            ``load`` not a Load.
        """
        p = as_poses(poses)
        deltas = as_deltas(delta, p.shape[0])
        if load is None:
            load = Load(self.bodies)
        elif not isinstance(load, Load):
            raise InputError(
                f"Robot.leg_forces: load must be a Load (hybrid_opt.kinematics.Load) or None, "
                f"got {type(load).__name__}"
            )
        with np.errstate(divide="ignore", invalid="ignore"):
            return leg_forces_batch(self.geometry, p, deltas, load)

    def joint_angles(self, poses, delta=0.5) -> np.ndarray:
        """The 18 joint angles: each leg's direction against its home direction, seen from
        the body carrying the joint.

        Parameters
        ----------
        poses : array_like, shape (N, 6) or (6,)
            End-effector poses relative to home, mm and rad.
        delta : float or array_like, shape (N,) or (N, 3)
            In [0, 1].

        Returns
        -------
        np.ndarray, shape (N, 18)
            rad in [0, pi], 0 at home; columns in the order of
            :data:`~hybrid_opt.kinematics.JOINT_NAMES` (hexapod base joints of legs 1-6 in
            the base frame, platform joints in A's frame, tripod lower joints of legs 7-9 in
            A's frame, upper joints in E's frame).

        Raises
        ------
        InputError
            Poses or delta not real, finite and of a known shape; delta outside [0, 1].
        """
        p = as_poses(poses)
        return joint_angles_batch(self.geometry, p, as_deltas(delta, p.shape[0]))

    def leg_pair_distances(self, poses, delta=0.5) -> np.ndarray:
        """The distances between the axes (joint-centre to joint-centre segments) of every
        two legs of one mechanism.

        Parameters
        ----------
        poses : array_like, shape (N, 6) or (6,)
            End-effector poses relative to home, mm and rad.
        delta : float or array_like, shape (N,) or (N, 3)
            In [0, 1].

        Returns
        -------
        np.ndarray, shape (N, 18)
            mm; columns in the order of :data:`~hybrid_opt.kinematics.PAIRS` (the 15
            hexapod pairs, then the 3 tripod pairs). A pair's clearance is this less the leg
            diameter.

        Raises
        ------
        InputError
            Poses or delta not real, finite and of a known shape; delta outside [0, 1].
        """
        p = as_poses(poses)
        return pair_distances_batch(self.geometry, p, as_deltas(delta, p.shape[0]))

    def hexapod_matrix(self, poses, delta=0.5) -> np.ndarray:
        """H of paper eq. 11, shape (N, 6, 6): column i = ``[s_i ; (R_A a_i) x s_i]``."""
        return self._batch(poses, delta, "H")["H"]

    def tripod_jacobian(self, poses, delta=0.5) -> np.ndarray:
        """``J_T = d(l7, l8, l9) / d(z_T, alpha_T, beta_T)``, shape (N, 3, 3), analytic."""
        return self._batch(poses, delta, "J")["J"]

    def det_hex_ratio(self, poses, delta=0.5) -> np.ndarray:
        """``det H(X) / det H(home)``, shape (N,), dimensionless and signed."""
        return self.evaluate(poses, delta)["det_hex_ratio"]

    def det_tri_ratio(self, poses, delta=0.5) -> np.ndarray:
        """``det J_T(X) / det J_T(home)``, shape (N,), dimensionless and signed."""
        return self.evaluate(poses, delta)["det_tri_ratio"]

    def stroke_margins(self, legs: np.ndarray) -> np.ndarray:
        """Distance of each leg to its nearer stroke limit, shape (N, 9), mm (< 0: outside)."""
        legs = np.asarray(legs, dtype=float)
        return np.minimum(legs - self.leg_min, self.leg_max - legs)

    def split(self, poses, delta=0.5) -> dict[str, np.ndarray]:
        """Platform A pose and tripod coordinates.

        Returns
        -------
        dict
            ``p_a`` (N, 3) mm, ``r_a`` (N, 3, 3), ``q_tri`` (N, 3) = (z_T mm, alpha_T rad,
            beta_T rad).
        """
        p = as_poses(poses)
        return split_batch(self.geometry, p, as_deltas(delta, p.shape[0]))

    @cached_property
    def casadi_function(self):
        """CasADi ``(pose[6], delta[3]) -> (legs[9], det_hex_ratio, det_tri_ratio)``."""
        from hybrid_opt.kinematics._symbolic import kinematics_function

        return kinematics_function(self.geometry, self.det_hex_home, self.det_tri_home)

    @cached_property
    def casadi_leg_derivatives(self):
        """CasADi ``(q[9], dq[9], ddq[9]) -> (l, dl, ddl)`` along a path, q = [pose, delta]."""
        from hybrid_opt.kinematics._symbolic import leg_derivatives_function

        return leg_derivatives_function(self.geometry)

    def __getstate__(self) -> dict:
        """The robot without its batch kernel: a process that unpickles it looks the kernel
        up in its own cache (whose digests it checks), not at a library path of this one."""
        state = dict(self.__dict__)
        state.pop("_leg_derivatives_batch", None)
        return state

    @cached_property
    def _leg_derivatives_batch(self):
        """:attr:`casadi_leg_derivatives` as a compiled batch loop
        (:func:`~hybrid_opt._runtime.kernel_cache.batched`: the virtual machine's results, 11x
        the speed of CasADi's compiled form through its calls: the paper's timing stage,
        0.272 -> 0.025 s), or None when it is not at hand
        (the virtual machine evaluates)."""
        from hybrid_opt._runtime.kernel_cache import batched

        return batched(self.casadi_leg_derivatives)

    def leg_derivatives(self, q, dq, ddq) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Legs along a path and their first two derivatives in the path parameter.

        Parameters
        ----------
        q, dq, ddq : np.ndarray, shape (M, 9)
            ``[pose, delta]`` (mm, rad, 1) and its first and second derivatives.

        Returns
        -------
        l, dl, ddl : np.ndarray, shape (M, 9)
            mm, mm per unit of the parameter, and per unit squared.
        """
        from hybrid_opt._runtime.kernel_cache import mapped

        q = np.asarray(q, float)
        kernel = self._leg_derivatives_batch
        if kernel is not None:
            return kernel(q, dq, ddq)
        fn = mapped(self.casadi_leg_derivatives, q.shape[0])
        out = fn(q.T, np.asarray(dq, float).T, np.asarray(ddq, float).T)
        return tuple(np.asarray(o).T for o in out)
