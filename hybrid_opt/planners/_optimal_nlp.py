"""The optimal planner's NLP: its structure, its blocks, its cache and its solver.

Decision variables (few, whatever the number of samples), each declared once with its bounds
and initial value (the pattern of CasADi's ``direct_multiple_shooting.py`` example):

- ``c_delta``, shape (n_delta, nd): control points of ``Delta(u)``, a clamped cubic B-spline
  (:mod:`hybrid_opt.paths._splines`), bounded by ``delta_bounds`` (nd = 1, or 3 for a
  per-freedom Delta);
- ``c_off``, shape (n_off, 3), mm: control points of the position offset
  ``offset(u) = phi(u) B(u) c_off`` from the nominal septic path, zero with three zero
  derivatives at both ends; orientation stays nominal;
- for ``objective: margin`` one more variable t (the smallest normalised margin), for
  ``objective: fast`` one per constraint point (the epigraph of ``max_i |dl_i/du| / v_i``);
- ``Z``, shape (m, n): the per-point inputs of the kinematics (offset, Delta and, for
  ``fast``, their u-derivatives), lifted into variables tied to the splines by linear
  equalities.

Constraints at each constraint point u_k: the nine legs within the stroke limits less the
margin, ``det_hex_ratio >= eps_hex``, ``det_tri_ratio >= eps_tri`` and
``|offset| <= max_offset``, each tightened by :data:`BACKOFF` so that IPOPT's tolerance
cannot leave a point on the wrong side. Where the robot has them, the chosen joints'
``cos(theta_k) >= cos(max_angle_k)`` and the chosen leg pairs' axis distance ``>=
clearance_limit`` (:attr:`Structure.joints`, :attr:`Structure.pairs`: one block per joint or
pair; the joints share a per-point kernel, each pair has its own).

Lifting makes each nonlinear constraint depend on one point's few inputs, so the constraint
Jacobian and the *exact* Hessian of the Lagrangian (which IPOPT uses: a limited-memory
Hessian took 25x longer here) are block-diagonal: they are assembled from each per-point
kernel's own symbolic Jacobian and Hessian (:mod:`~hybrid_opt.planners._nlp_derivatives`),
mapped over the points. The NLP is built once per
:class:`Structure` (robot, points, options) and cached; start, goal and v_max are parameters
and the margins enter as bounds.
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from hybrid_opt._runtime.interrupts import raise_if_stopped
from hybrid_opt._runtime.kernel_cache import compiled, together
from hybrid_opt.paths import bspline_basis, nominal_of, offset_basis
from hybrid_opt.planners._nlp_declaration import Bound, Declaration, constant
from hybrid_opt.planners._nlp_derivatives import Kernel, Lifted, differentiated

if TYPE_CHECKING:
    from hybrid_opt.kinematics import Robot
    from hybrid_opt.problem import Problem

__all__ = [
    "BACKOFF",
    "UNSCALED",
    "IpoptRun",
    "OptimalNLP",
    "Seed",
    "Structure",
    "cached",
    "get_nlp",
    "robot_fingerprint",
]

#: tightening of the constraints inside the NLP: stroke (mm), ratios, offset (mm), force (N),
#: a joint angle's cosine (5e-5 rad at 12 deg) and a clearance (mm)
BACKOFF = {
    "stroke": 1e-3,
    "ratio": 1e-4,
    "offset": 1e-3,
    "force": 1e-2,
    "joint": 1e-5,
    "clearance": 1e-3,
}
#: weights of the ``smooth`` objective
W_OFFSET, W_DELTA_D1, W_DELTA_D2 = 10.0, 1.0, 1.0
#: weight of the smoothness regulariser under the ``margin`` and ``fast`` objectives
W_REGULARISE = 1e-3
INF = np.inf
#: IPOPT's options for a warm start (a later certification round): start from the given
#: primal and dual point, pushed off the bounds only slightly, with a small barrier
WARM = {
    "ipopt.warm_start_init_point": "yes",
    "ipopt.warm_start_bound_push": 1e-9,
    "ipopt.warm_start_bound_frac": 1e-9,
    "ipopt.warm_start_slack_bound_push": 1e-9,
    "ipopt.warm_start_slack_bound_frac": 1e-9,
    "ipopt.warm_start_mult_bound_push": 1e-9,
    "ipopt.mu_init": 1e-5,
}


#: MUMPS without its scaling of the KKT matrix, for the ``fast`` objective: the same
#: iterations on every problem of the suite and the same results to ~1e-7 (relative
#: durations), 17-19 % less time on the paper's example and on detour.yaml (34 and 44
#: iterations; best of 3 in one process, one run bracketed by two of the default: 0.80 s
#: against 0.98 / 0.97 s on the paper; most of a ``fast`` solve is MUMPS on its KKT system). Not for
#: ``smooth``: its solution moved on narrow_goal.yaml (one of many equally smooth ones).
UNSCALED = {"ipopt.mumps_scaling": 0, "ipopt.mumps_permuting_scaling": 0}


def robot_fingerprint(robot: Robot) -> str:
    """A digest of what the NLP's structure depends on: geometry and limits."""
    h = hashlib.sha1()
    g = robot.geometry
    for arr in (
        g.base_joints,
        g.platform_joints,
        g.lower_joints,
        g.upper_joints,
        g.tool_offset,
        robot.leg_min,
        robot.leg_max,
        np.array([g.h_hex, g.h_tri]),
    ):
        h.update(np.ascontiguousarray(arr, dtype=float).tobytes())
    return h.hexdigest()


@dataclass(frozen=True)
class Structure:
    """What an NLP is built for; equal structures share one built solver."""

    fingerprint: str
    points: tuple[float, ...]
    n_delta: int
    n_off: int
    per_freedom: bool
    objective: str
    max_iter: int
    #: a task segment's pass-through waypoints (u), where the offset is zero
    zeros: tuple[float, ...] = ()
    #: IPOPT started from a previous round's primal and dual solution (see :data:`WARM`)
    warm: bool = False
    #: the force condition's load (:meth:`~hybrid_opt.kinematics.Load.statics_key`), or ()
    #: without one: the static leg forces are then lifted variables bounded by the caps
    statics: tuple[float, ...] = ()
    #: the joints (0-based, order of :data:`~hybrid_opt.kinematics.JOINT_NAMES`) whose angle
    #: rows the NLP holds, each ``cos(theta) >= cos(joint_limits)`` at every point
    joints: tuple[int, ...] = ()
    #: the leg pairs (0-based, order of :data:`~hybrid_opt.kinematics.PAIRS`) whose clearance
    #: rows it holds, each ``distance >= clearance_limit`` (mm) at every point
    pairs: tuple[int, ...] = ()


@dataclass(frozen=True)
class Seed:
    """Control points to start IPOPT from: ``c_delta`` (n_delta, nd) and ``c_off`` (n_off, 3)
    mm."""

    c_delta: np.ndarray
    c_off: np.ndarray


@dataclass(frozen=True)
class IpoptRun:
    """One IPOPT solve: the unpacked variables, the objective and IPOPT's verdict."""

    values: dict[str, np.ndarray]
    f: float
    time_s: float
    status: str
    success: bool
    iterations: int
    #: the constraint points (u) of the NLP solved
    points: np.ndarray | None = None
    #: the multipliers of the variables' bounds and of the constraints, block by block
    lam_x: dict[str, np.ndarray] | None = None
    lam_g: dict[str, np.ndarray] | None = None

    @property
    def seed(self) -> Seed:
        """The solution's control points, to warm-start the next solve."""
        return Seed(self.values["c_delta"], self.values["c_off"])


def _trapezoid_weights(u: np.ndarray) -> np.ndarray:
    w = np.zeros_like(u)
    du = np.diff(u)
    w[:-1] += du / 2
    w[1:] += du / 2
    return w


class OptimalNLP:
    """The NLP of one structure, built once; :meth:`solve` runs IPOPT on a problem."""

    def __init__(self, robot: Robot, st: Structure):
        t0 = time.perf_counter()
        self.st = st
        self.u = np.asarray(st.points)
        self.nd = 3 if st.per_freedom else 1
        functions = {"point": (self._point_function(robot, self.nd), 1)}
        if st.statics:
            functions["statics"] = (self._statics_function(robot, self.nd, st.statics), 2)
        if st.joints:
            functions["joint_cos"] = (self._row_function(robot, self.nd, "joint"), 1)
        for k in st.pairs:
            functions[f"clearance_{k + 1}"] = (
                self._row_function(robot, self.nd, "clearance", k),
                1,
            )
        if st.objective == "fast":
            functions["rate"] = (self._rate_function(robot, self.nd), 1)
        kernels = {k: differentiated(f, n_diff) for k, (f, n_diff) in functions.items()}
        # each function compiled from the cache where it is there (the others are scheduled
        # for a background compile, or compiled now: HYBRID_OPT_COMPILE), else the SX one
        built, counts = {}, [0, 0]
        with together():  # one background process for all of them
            fns_of = {k: [compiled(f) for f in kn.functions()] for k, kn in kernels.items()}
        for k, kernel in kernels.items():
            fns = fns_of[k]
            counts[0] += sum(f is not None for f in fns)
            counts[1] += len(fns)
            built[k] = kernel.with_functions(
                *(c or f for c, f in zip(fns, kernel.functions(), strict=True))
            )
        #: how the per-point kernels were evaluated: ``compiled`` (C from the cache, or
        #: compiled by this build), ``sx`` (CasADi's virtual machine) or ``partly compiled``
        self.kernels = (
            "compiled" if counts[0] == counts[1] else "sx" if counts[0] == 0 else "partly compiled"
        )
        self.solver = self._formulate(robot, built)
        self.build_time_s = time.perf_counter() - t0

    def _formulate(self, robot: Robot, kernels: dict[str, Kernel]) -> ca.Function:
        """Declare the variables and constraints with the per-point ``kernels`` (``point``
        and, for ``fast``, ``rate``...: SX or compiled) and build IPOPT's solver, its
        constraint Jacobian and Lagrangian Hessian from the kernels' own
        (:mod:`~hybrid_opt.planners._nlp_derivatives`)."""
        calls = Lifted()
        st, u, nd = self.st, self.u, self.nd
        n = len(u)
        fast = st.objective == "fast"
        h_leg = 0.5 * (robot.leg_max - robot.leg_min)

        bd, phi = bspline_basis(u, st.n_delta), offset_basis(u, st.n_off, 0, st.zeros)
        dbd = bspline_basis(u, st.n_delta, 1) if fast else None
        dphi = offset_basis(u, st.n_off, 1, st.zeros) if fast else None

        def lifted_seed(s: Seed) -> np.ndarray:
            cd = np.asarray(s.c_delta, dtype=float).reshape(st.n_delta, nd)
            co = np.asarray(s.c_off, dtype=float).reshape(st.n_off, 3)
            z = [phi @ co, bd @ cd] + ([dphi @ co, dbd @ cd] if fast else [])
            return np.hstack(z).T  # (m, n): one column per point

        def stroke(problem: Problem, side: int):
            r = problem.robot
            lo = r.leg_min + problem.margins.stroke + BACKOFF["stroke"]
            hi = r.leg_max - problem.margins.stroke - BACKOFF["stroke"]
            return (lo if side < 0 else hi)[:, None]

        def ratio_floor(name: str) -> Bound:
            return lambda problem: getattr(problem.margins, name) + BACKOFF["ratio"]

        def offset_bound(problem: Problem) -> float:
            return problem.detour.max_offset

        def joint_floor(k: int) -> Bound:
            return lambda p: np.cos(p.joint_limits[k]) + BACKOFF["joint"]

        def clearance_floor(problem: Problem) -> float:
            return problem.clearance_limit + BACKOFF["clearance"]

        d = Declaration()

        def delta_bound(side: int) -> Bound:
            """delta_bounds, and a segment's fixed start Delta on the first control point
            (a clamped B-spline starts at it)."""

            def bound(p):
                out = np.full((st.n_delta, nd), p.delta_bounds[side])
                if p.delta_start is not None:
                    out[0, :] = np.asarray(p.delta_start)[:nd]
                return out

            return bound

        cd = d.variable(
            "c_delta",
            ca.MX.sym("c_delta", st.n_delta, nd),
            delta_bound(0),
            delta_bound(1),
            lambda s: np.asarray(s.c_delta, dtype=float).reshape(st.n_delta, nd),
        )
        co = d.variable(
            "c_off",
            ca.MX.sym("c_off", st.n_off, 3),
            lambda p: -offset_bound(p),
            offset_bound,
            lambda s: np.asarray(s.c_off, dtype=float).reshape(st.n_off, 3),
        )
        lifted = [ca.mtimes(ca.DM(phi), co).T, ca.mtimes(ca.DM(bd), cd).T]
        if fast:
            lifted += [ca.mtimes(ca.DM(dphi), co).T, ca.mtimes(ca.DM(dbd), cd).T]
        m = (3 + nd) * (2 if fast else 1)  # lifted inputs per point
        # parameters: the nominal poses at the points and their u-derivatives (6, n) each,
        # v_max (9), the offset scale; so one structure serves any start, goal and waypoints
        par = ca.MX.sym("p", 12 * n + 9 + 1)
        nom = ca.reshape(par[0 : 6 * n], 6, n)
        nom_d = ca.reshape(par[6 * n : 12 * n], 6, n)
        v_max, offset_scale = par[12 * n : 12 * n + 9], par[12 * n + 9]
        zz = ca.MX.sym("Z", m, n)
        legs, rh, rt, off2 = calls.call(kernels["point"], n, [zz[: 3 + nd, :]], [nom])

        w = ca.DM(_trapezoid_weights(u))
        j_off = W_OFFSET * ca.dot(w, ca.sum1(zz[0:3, :] ** 2).T) / offset_scale**2
        d1 = cd[1:, :] - cd[:-1, :]
        d2 = cd[2:, :] - 2 * cd[1:-1, :] + cd[:-2, :]
        # Among equally smooth solutions (any constant Delta that works, say), IPOPT's
        # interior-point path ends inside the feasible set, away from its boundary.
        j_smooth = j_off + W_DELTA_D1 * ca.sumsqr(d1) + W_DELTA_D2 * ca.sumsqr(d2)

        # the blocks, in the order the solver sees them
        d.constraint("link", zz - ca.vertcat(*lifted), constant(0.0), constant(0.0))
        if st.objective == "margin":
            t = d.variable("t", ca.MX.sym("t"), constant(0.0), constant(INF), lambda s: 0.0)
            scaled = legs / ca.repmat(ca.DM(h_leg), 1, n)
            d.constraint(
                "legs_low", scaled - t, lambda p: stroke(p, -1) / h_leg[:, None], constant(INF)
            )
            d.constraint(
                "legs_high", scaled + t, constant(-INF), lambda p: stroke(p, 1) / h_leg[:, None]
            )
            d.constraint("det_hex_ratio", rh - t, ratio_floor("det_hex_ratio"), constant(INF))
            d.constraint("det_tri_ratio", rt - t, ratio_floor("det_tri_ratio"), constant(INF))
            f = -t + W_REGULARISE * j_smooth
        else:
            d.constraint("legs", legs, lambda p: stroke(p, -1), lambda p: stroke(p, 1))
            d.constraint("det_hex_ratio", rh, ratio_floor("det_hex_ratio"), constant(INF))
            d.constraint("det_tri_ratio", rt, ratio_floor("det_tri_ratio"), constant(INF))
            f = j_smooth
        if fast:
            big_t = d.variable(
                "T", ca.MX.sym("T", 1, n), constant(0.0), constant(INF), lambda s: 1.0, True
            )
            (rates,) = calls.call(kernels["rate"], n, [zz], [nom, nom_d])  # (9, n)
            rate = rates / ca.repmat(v_max, 1, n)
            tt = ca.repmat(big_t, 9, 1)
            d.constraint("rate_low", tt - rate, constant(0.0), constant(INF))
            d.constraint("rate_high", tt + rate, constant(0.0), constant(INF))
            f = ca.dot(w, big_t.T) + W_REGULARISE * j_smooth
        d.constraint(
            "offset",
            off2,
            constant(-INF),
            lambda p: max(offset_bound(p) - BACKOFF["offset"], 0.0) ** 2,
        )
        if st.statics:
            # the static leg forces (N), lifted: H f = W_A and J_T^T f = J_E^T W_E at every
            # point, f within the caps (less the back-off)
            def force_bound(side: int) -> Bound:
                def bound(p):
                    return side * np.maximum(p.force_limits - BACKOFF["force"], 0.0)[:, None]

                return bound

            forces = d.variable(
                "forces",
                ca.MX.sym("F", 9, n),
                force_bound(-1),
                force_bound(1),
                constant(0.0),
                True,
            )
            (residual,) = calls.call(kernels["statics"], n, [zz[: 3 + nd, :], forces], [nom])
            d.constraint("statics", residual, constant(0.0), constant(0.0))
        if st.joints:
            (cosines,) = calls.call(kernels["joint_cos"], n, [zz[: 3 + nd, :]], [nom])  # (18, n)
            for k in st.joints:
                d.constraint(f"joint_{k + 1}", cosines[k, :], joint_floor(k), constant(INF))
        for k in st.pairs:  # the pair's axis distance (1, n), mm
            (distance,) = calls.call(kernels[f"clearance_{k + 1}"], n, [zz[: 3 + nd, :]], [nom])
            d.constraint(f"clearance_{k + 1}", distance, clearance_floor, constant(INF))
        d.variable("Z", zz, constant(-INF), constant(INF), lifted_seed, True)  # bounded by links

        self.declaration = d
        x, g = ca.vertcat(*d.x), ca.vertcat(*d.g)
        self.nx, self.ng = x.shape[0], g.shape[0]
        opts = {
            **(WARM if st.warm else {}),
            "ipopt.print_level": 0,
            "print_time": False,
            "ipopt.sb": "yes",
            "ipopt.max_iter": st.max_iter,
            "ipopt.tol": 1e-6,
            "ipopt.acceptable_tol": 1e-4,
            "ipopt.acceptable_iter": 5,
            "ipopt.mu_strategy": "adaptive",
            # AMD ordering: the KKT system is block-banded; measured the same time as the
            # automatic choice at 101 samples and 12-18 % less at 401-801, with linear growth
            "ipopt.mumps_pivot_order": 0,
            **(UNSCALED if fast else {}),
        }
        nlp, derivatives = calls.problem(x, par, f, g)
        return ca.nlpsol("hybrid_opt", "ipopt", nlp, {**opts, **derivatives})

    @staticmethod
    def _lifted_q(z, nom, nd: int):
        """``q = [pose, delta]`` (9) of a point from its lifted block ``[offset (3), Delta
        (nd)]`` and its nominal pose; the same for their u-derivatives."""
        delta = z[3 : 3 + nd] if nd == 3 else ca.repmat(z[3], 3, 1)
        return ca.vertcat(nom + ca.vertcat(z[0:3], ca.SX.zeros(3)), delta)

    @staticmethod
    def _point_function(robot: Robot, nd: int) -> ca.Function:
        """``(z[3 + nd], nominal pose[6]) -> (legs[9], det_hex_ratio, det_tri_ratio, |off|^2)``."""
        z = ca.SX.sym("z", 3 + nd)
        nom = ca.SX.sym("nom", 6)
        q = OptimalNLP._lifted_q(z, nom, nd)
        legs, rh, rt = robot.casadi_function(q[0:6], q[6:9])
        return ca.Function("point", [z, nom], [legs, rh, rt, ca.sumsqr(z[0:3])])

    @staticmethod
    def _statics_function(robot: Robot, nd: int, statics: tuple) -> ca.Function:
        """``(z[3 + nd], f[9], nominal pose[6]) -> residual[9]`` of the static equilibrium
        (:func:`~hybrid_opt.kinematics.statics_function`) under the structure's load."""
        from hybrid_opt.kinematics import Load, statics_function

        z, nom, f = ca.SX.sym("z", 3 + nd), ca.SX.sym("nom", 6), ca.SX.sym("f", 9)
        q = OptimalNLP._lifted_q(z, nom, nd)
        fn = statics_function(robot.geometry, Load.from_statics_key(statics))
        return ca.Function("statics_point", [z, f, nom], [fn(q[0:6], q[6:9], f)])

    @staticmethod
    def _row_function(robot: Robot, nd: int, kind: str, k: int = 0) -> ca.Function:
        """``(z[3 + nd], nominal pose[6]) -> cos(theta)[18]`` of the joints (``kind="joint"``,
        dimensionless), or the axis distance of leg pair k (``"clearance"``, k 0-based, mm: the
        square root of :func:`~hybrid_opt.kinematics.joints_function`'s ``distance_sq``, C1
        where the two legs are not parallel).

        Each kernel is compiled once per geometry. The 18 cosines share one (631 instructions
        on the default robot, fewer than the point kernel's 816); each pair has its own,
        CasADi keeping only what its one output needs (about 310 instructions, against 3500
        for all 18 pairs), so the few pairs near their limit cost only their share (0.04
        against 0.08 s for three pairs on paper.yaml with 51.2 mm legs, ``smooth``).
        """
        from hybrid_opt.kinematics import PAIRS, joints_function

        z, nom = ca.SX.sym("z", 3 + nd), ca.SX.sym("nom", 6)
        q = OptimalNLP._lifted_q(z, nom, nd)
        cosines, distance_sq = joints_function(robot.geometry)(q[0:6], q[6:9])
        if kind == "joint":
            return ca.Function("joint_cos", [z, nom], [cosines])
        i, j = PAIRS[k]
        return ca.Function(f"clearance_{i}_{j}", [z, nom], [ca.sqrt(distance_sq[k])])

    @staticmethod
    def _rate_function(robot: Robot, nd: int) -> ca.Function:
        """``(z, nominal pose, its u-derivative) -> dl/du[9]`` (mm per unit u), from the
        robot's chain-rule leg derivatives."""
        k = 3 + nd
        z = ca.SX.sym("z", 2 * k)
        nom, nom_d = ca.SX.sym("nom", 6), ca.SX.sym("nom_d", 6)
        q = OptimalNLP._lifted_q(z[:k], nom, nd)
        dq = OptimalNLP._lifted_q(z[k:], nom_d, nd)
        rate = robot.casadi_leg_derivatives(q, dq, ca.SX.zeros(9))[1]
        return ca.Function("leg_rates", [z, nom, nom_d], [rate])

    def params(self, problem: Problem) -> np.ndarray:
        """The NLP's parameters: the nominal poses at the points and their u-derivatives
        (mm, rad), v_max (mm/s), offset scale (mm)."""
        return np.concatenate(
            [
                nominal_of(problem).poses(self.u).ravel(),  # point by point: reshape's columns
                nominal_of(problem).poses(self.u, 1).ravel(),
                problem.v_max,
                [max(problem.detour.max_offset, 1.0)],
            ]
        )

    def solve(self, problem: Problem, seed: Seed, warm: IpoptRun | None = None) -> IpoptRun:
        """Run IPOPT on ``problem`` from ``seed`` (the lifted Z follow from its splines), or
        from a previous round's solution ``warm`` (its points a subset of this NLP's: the
        variables and multipliers of those points carried over, the added points' variables
        from the seed and their multipliers zero; for an NLP built with ``warm=True``).

        Raises
        ------
        Interrupted
            A signal (SIGINT, or one :func:`~hybrid_opt._runtime.interrupts.handle_signals` catches)
            stopped the solve.
        """
        d = self.declaration
        t0 = time.perf_counter()
        start = {"x0": d.initial(seed)}
        if warm is not None and warm.lam_x is not None:
            cols = np.searchsorted(self.u, warm.points)
            if not np.allclose(self.u[np.minimum(cols, len(self.u) - 1)], warm.points):
                raise ValueError("a warm start's points must be among the NLP's")

            def primal(b):
                """An added point's values: the lifted Z from the splines (exact), other
                per-point variables (the epigraph T) interpolated from the old points."""
                prev = warm.values.get(b.name)
                if b.per_point and b.name != "Z" and prev is not None:
                    return np.vstack([np.interp(self.u, warm.points, row) for row in prev])
                return b.flat(b.initial(seed)).reshape(b.shape, order="F")

            start = {
                "x0": d.carry("variables", warm.values, cols, primal),
                "lam_x0": d.carry("variables", warm.lam_x, cols, lambda b: 0.0),
                "lam_g0": d.carry("constraints", warm.lam_g, cols, lambda b: 0.0),
            }
        sol = self.solver(**start, p=self.params(problem), **d.bounds(problem))
        elapsed = time.perf_counter() - t0
        stats = self.solver.stats()
        # a signal stops IPOPT early with a status, not an exception: raise it again, so that
        # an interrupted solve never yields a path (let alone a certified one)
        raise_if_stopped(str(stats.get("return_status", "")))
        values = d.unpack(np.asarray(sol["x"]).ravel())
        # IPOPT may leave a variable past its bound by its bound_relax_factor (1e-8): the
        # control points are put back within delta_bounds and the offset bound, so the path
        # reported (and certified) keeps them exactly
        lo, hi = problem.delta_bounds
        values["c_delta"] = np.clip(values["c_delta"], lo, hi)
        bound = problem.detour.max_offset
        values["c_off"] = np.clip(values["c_off"], -bound, bound)
        return IpoptRun(
            values=values,
            f=float(sol["f"]),
            time_s=elapsed,
            status=str(stats.get("return_status", "unknown")),
            success=bool(stats.get("success", False)),
            iterations=int(stats.get("iter_count", -1)),
            points=self.u,
            lam_x=d.unpack(np.asarray(sol["lam_x"]).ravel()),
            lam_g=d.unpack(np.asarray(sol["lam_g"]).ravel(), "constraints"),
        )


_CACHE: dict[Structure, OptimalNLP] = {}
_CACHE_SIZE = 16


def get_nlp(robot: Robot, st: Structure) -> tuple[OptimalNLP, bool]:
    """The NLP of a structure, built on first use (returns it and whether it was cached)."""
    if st in _CACHE:
        return _CACHE[st], True
    if len(_CACHE) >= _CACHE_SIZE:
        _CACHE.pop(next(iter(_CACHE)))
    nlp = OptimalNLP(robot, st)
    _CACHE[st] = nlp
    return nlp, False


def cached() -> int:
    """How many NLPs this process holds built (:func:`get_nlp`)."""
    return len(_CACHE)


def clear_cache() -> None:
    """Forget every built NLP (benchmarks time the build this way)."""
    _CACHE.clear()
