"""The optimal planner: the paper's greedy loops recast as one CasADi NLP, solved by IPOPT.

Decision variables (few, whatever the number of samples):

- ``c_delta``, shape (n_delta,) or (n_delta, 3): control points of ``Delta(u)``, a clamped
  cubic B-spline (:mod:`hybrid_opt.planners.splines`), bounded by ``delta_bounds``;
- ``c_off``, shape (n_off, 3), mm: control points of the position offset
  ``offset(u) = phi(u) B(u) c_off`` from the nominal septic path, zero with three zero
  derivatives at both ends; orientation stays nominal;
- for ``objective: margin`` one more variable t (the smallest normalised margin), for
  ``objective: fast`` one per constraint point (the epigraph of ``max_i |dl_i/du| / v_i``).

Constraints at each constraint point u_k (the planning samples, plus points added by the
certification rounds): the nine legs within the stroke limits less the margin,
``det_hex_ratio >= eps_hex``, ``det_tri_ratio >= eps_tri`` and ``|offset| <= max_offset``,
each tightened by :data:`BACKOFF` so that IPOPT's tolerance cannot leave a sample on the
wrong side. The per-sample kinematics is one CasADi SX function mapped over the points; the
whole NLP depends on the decision variables only through constant basis matrices, and
IPOPT uses a limited-memory Hessian, so an iteration costs one mapped evaluation of the
kinematics and its Jacobian (linear in the number of points). The NLP is built once per
structure (robot, points, options) and cached; start, goal, Delta and v_max are parameters.

After the solve, the path is re-checked densely (``certify``); if it fails between points,
the worst u of each broken run is added as a constraint point and the NLP re-solved, warm
started, at most ``optimal.max_rounds`` times.
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from hybrid_opt.certify import PlannedPath, PlanResult, certify, offset_path
from hybrid_opt.feasibility import check_poses
from hybrid_opt.path import nominal_poses, sample_u, septic
from hybrid_opt.planners.endpoints import check_endpoints
from hybrid_opt.planners.nominal import infeasible_result
from hybrid_opt.planners.splines import (
    OffsetFunction,
    SplineFunction,
    bspline_basis,
    offset_basis,
)

#: tightening of the constraints inside the NLP: stroke (mm), ratios, offset (mm)
BACKOFF = {"stroke": 1e-3, "ratio": 1e-4, "offset": 1e-3}
#: weights of the ``smooth`` objective
W_OFFSET, W_DELTA_D1, W_DELTA_D2 = 10.0, 1.0, 1.0
#: weight of the smoothness regulariser under the ``margin`` and ``fast`` objectives
W_REGULARISE = 1e-3


def robot_fingerprint(robot) -> str:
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


def _trapezoid_weights(u: np.ndarray) -> np.ndarray:
    w = np.zeros_like(u)
    du = np.diff(u)
    w[:-1] += du / 2
    w[1:] += du / 2
    return w


class OptimalNLP:
    """The NLP of one structure, built once; :meth:`solve` runs IPOPT on a problem.

    The per-point inputs of the kinematics (offset, Delta and, for ``fast``, their
    u-derivatives) are lifted into variables ``Z`` tied to the spline variables by linear
    equalities. The nonlinear constraints then depend on one point's few inputs each, so
    their Jacobian and the Hessian of the Lagrangian are block-diagonal and CasADi computes
    them with a handful of directional sweeps of the mapped per-point function.
    """

    def __init__(self, robot, st: Structure):
        t0 = time.perf_counter()
        self.st = st
        u = np.asarray(st.points)
        n = len(u)
        self.u = u
        nd = 3 if st.per_freedom else 1
        self.nd = nd
        fast = st.objective == "fast"
        m = (3 + nd) * (2 if fast else 1)  # lifted inputs per point
        self.m = m
        cd = ca.MX.sym("c_delta", st.n_delta, nd)
        co = ca.MX.sym("c_off", st.n_off, 3)
        zz = ca.MX.sym("Z", m, n)
        par = ca.MX.sym("p", 6 + 6 + 9 + 1)  # start, goal, v_max, offset scale
        start, goal = par[0:6], par[6:12]
        v_max, offset_scale = par[12:21], par[21]

        bd = bspline_basis(u, st.n_delta)
        phi = offset_basis(u, st.n_off)
        self.bd, self.phi = bd, phi
        lifted = [ca.mtimes(ca.DM(phi), co).T, ca.mtimes(ca.DM(bd), cd).T]
        if fast:
            lifted += [
                ca.mtimes(ca.DM(offset_basis(u, st.n_off, 1)), co).T,
                ca.mtimes(ca.DM(bspline_basis(u, st.n_delta, 1)), cd).T,
            ]
        self.dphi = offset_basis(u, st.n_off, 1) if fast else None
        self.dbd = bspline_basis(u, st.n_delta, 1) if fast else None
        link = ca.vec(zz) - ca.vec(ca.vertcat(*lifted))  # = 0

        sblend = septic(u)
        nom = ca.repmat(start, 1, n) + ca.mtimes(goal - start, ca.DM(sblend[0]).T)  # (6, n)
        point = self._point_function(robot, nd).map(n)
        legs, rh, rt, off2 = point(zz[: 3 + nd, :], nom)

        w = ca.DM(_trapezoid_weights(u))
        j_off = W_OFFSET * ca.dot(w, ca.sum1(zz[0:3, :] ** 2).T) / offset_scale**2
        d1 = cd[1:, :] - cd[:-1, :]
        d2 = cd[2:, :] - 2 * cd[1:-1, :] + cd[:-2, :]
        # Among equally smooth solutions (any constant Delta that works, say), IPOPT's
        # interior-point path ends inside the feasible set, away from its boundary.
        j_smooth = j_off + W_DELTA_D1 * ca.sumsqr(d1) + W_DELTA_D2 * ca.sumsqr(d2)

        h_leg = 0.5 * (robot.leg_max - robot.leg_min)
        self.h_leg = h_leg
        x_parts = [ca.vec(cd), ca.vec(co)]
        g_parts = [link]
        if st.objective == "margin":
            t = ca.MX.sym("t")
            x_parts.append(t)
            scaled = legs / ca.repmat(ca.DM(h_leg), 1, n)
            g_parts += [ca.vec(scaled - t), ca.vec(scaled + t), (rh - t).T, (rt - t).T]
            f = -t + W_REGULARISE * j_smooth
        else:
            g_parts += [ca.vec(legs), rh.T, rt.T]
            f = j_smooth
        if fast:
            big_t = ca.MX.sym("T", n)
            x_parts.append(big_t)
            nom_d = ca.mtimes(goal - start, ca.DM(sblend[1]).T)  # (6, n)
            rates = self._rate_function(robot, nd).map(n)(zz, nom, nom_d)  # (9, n)
            rate = rates / ca.repmat(v_max, 1, n)
            tt = ca.repmat(big_t.T, 9, 1)
            g_parts += [ca.vec(tt - rate), ca.vec(tt + rate)]
            f = ca.dot(w, big_t) + W_REGULARISE * j_smooth
        g_parts.append(off2.T)
        x_parts.append(ca.vec(zz))
        x = ca.vertcat(*x_parts)
        g = ca.vertcat(*g_parts)
        self.nx, self.ng = x.shape[0], g.shape[0]
        self.n_link = m * n
        opts = {
            "ipopt.print_level": 0,
            "print_time": False,
            "ipopt.sb": "yes",
            "ipopt.max_iter": st.max_iter,
            "ipopt.tol": 1e-6,
            "ipopt.acceptable_tol": 1e-4,
            "ipopt.acceptable_iter": 5,
            "ipopt.mu_strategy": "adaptive",
            # AMD ordering: the KKT system is block-banded; measured 35% less time in IPOPT
            # than the automatic choice at 101 samples and linear growth to 801
            "ipopt.mumps_pivot_order": 0,
        }
        self.solver = ca.nlpsol("hybrid_opt", "ipopt", {"x": x, "p": par, "f": f, "g": g}, opts)
        self.build_time_s = time.perf_counter() - t0

    @staticmethod
    def _lifted_q(z, nom, nd: int):
        """``q = [pose, delta]`` (9) of a point from its lifted block ``[offset (3), Delta
        (nd)]`` and its nominal pose; the same for their u-derivatives."""
        delta = z[3 : 3 + nd] if nd == 3 else ca.repmat(z[3], 3, 1)
        return ca.vertcat(nom + ca.vertcat(z[0:3], ca.SX.zeros(3)), delta)

    @staticmethod
    def _point_function(robot, nd: int) -> ca.Function:
        """``(z[3 + nd], nominal pose[6]) -> (legs[9], det_hex_ratio, det_tri_ratio, |off|^2)``."""
        z = ca.SX.sym("z", 3 + nd)
        nom = ca.SX.sym("nom", 6)
        q = OptimalNLP._lifted_q(z, nom, nd)
        legs, rh, rt = robot.casadi_function(q[0:6], q[6:9])
        return ca.Function("point", [z, nom], [legs, rh, rt, ca.sumsqr(z[0:3])])

    @staticmethod
    def _rate_function(robot, nd: int) -> ca.Function:
        """``(z, nominal pose, its u-derivative) -> dl/du[9]`` (mm per unit u), from the
        robot's chain-rule leg derivatives."""
        k = 3 + nd
        z = ca.SX.sym("z", 2 * k)
        nom, nom_d = ca.SX.sym("nom", 6), ca.SX.sym("nom_d", 6)
        q = OptimalNLP._lifted_q(z[:k], nom, nd)
        dq = OptimalNLP._lifted_q(z[k:], nom_d, nd)
        rate = robot.casadi_leg_derivatives(q, dq, ca.SX.zeros(9))[1]
        return ca.Function("leg_rates", [z, nom, nom_d], [rate])

    # --- bounds --------------------------------------------------------------------------

    def bounds(self, problem) -> dict:
        st, n = self.st, len(self.u)
        lo_d, hi_d = problem.delta_bounds
        ncd = st.n_delta * self.nd
        ncoff = st.n_off * 3
        vmax_off = problem.detour.max_offset
        lbx = [np.full(ncd, lo_d), np.full(ncoff, -vmax_off)]
        ubx = [np.full(ncd, hi_d), np.full(ncoff, vmax_off)]
        lbg_link = [np.zeros(self.n_link)]
        robot = problem.robot
        lo = robot.leg_min + problem.margins.stroke + BACKOFF["stroke"]
        hi = robot.leg_max - problem.margins.stroke - BACKOFF["stroke"]
        eh = problem.margins.det_hex_ratio + BACKOFF["ratio"]
        et = problem.margins.det_tri_ratio + BACKOFF["ratio"]
        inf = np.inf
        if st.objective == "margin":
            lbx.append([0.0])
            ubx.append([inf])
            lbg = [
                np.tile(lo / self.h_leg, n),
                np.full(9 * n, -inf),
                np.full(n, eh),
                np.full(n, et),
            ]
            ubg = [
                np.full(9 * n, inf),
                np.tile(hi / self.h_leg, n),
                np.full(n, inf),
                np.full(n, inf),
            ]
        else:
            lbg = [np.tile(lo, n), np.full(n, eh), np.full(n, et)]
            ubg = [np.tile(hi, n), np.full(n, inf), np.full(n, inf)]
        if st.objective == "fast":
            lbx.append(np.zeros(n))
            ubx.append(np.full(n, inf))
            lbg += [np.zeros(18 * n)]
            ubg += [np.full(18 * n, inf)]
        off_max = max(vmax_off - BACKOFF["offset"], 0.0)
        lbg.append(np.full(n, -inf))
        ubg.append(np.full(n, off_max**2))
        lbx.append(np.full(self.n_link, -inf))  # Z: bounded through the links
        ubx.append(np.full(self.n_link, inf))
        return {
            "lbx": np.concatenate(lbx),
            "ubx": np.concatenate(ubx),
            "lbg": np.concatenate(lbg_link + lbg),
            "ubg": np.concatenate(lbg_link + ubg),
        }

    def params(self, problem) -> np.ndarray:
        return np.concatenate(
            [
                problem.start,
                problem.goal,
                problem.v_max,
                [max(problem.detour.max_offset, 1.0)],
            ]
        )

    def initial_x(self, c_delta: np.ndarray, c_off: np.ndarray) -> np.ndarray:
        st, n = self.st, len(self.u)
        parts = [
            np.asarray(c_delta, dtype=float).reshape(st.n_delta, self.nd).ravel(order="F"),
            np.asarray(c_off, dtype=float).reshape(st.n_off, 3).ravel(order="F"),
        ]
        if st.objective == "margin":
            parts.append([0.0])
        if st.objective == "fast":
            parts.append(np.ones(n))
        c_delta = np.asarray(c_delta, dtype=float).reshape(st.n_delta, self.nd)
        c_off = np.asarray(c_off, dtype=float).reshape(st.n_off, 3)
        z = [self.phi @ c_off, self.bd @ c_delta]
        if st.objective == "fast":
            z += [self.dphi @ c_off, self.dbd @ c_delta]
        parts.append(np.hstack(z).ravel())  # per point contiguous, as vec(Z)
        return np.concatenate(parts)

    def unpack(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        st = self.st
        ncd = st.n_delta * self.nd
        c_delta = x[:ncd].reshape(self.nd, st.n_delta).T
        c_off = x[ncd : ncd + 3 * st.n_off].reshape(3, st.n_off).T
        return c_delta, c_off

    def solve(self, problem, x0: np.ndarray) -> dict:
        b = self.bounds(problem)
        t0 = time.perf_counter()
        sol = self.solver(x0=x0, p=self.params(problem), **b)
        elapsed = time.perf_counter() - t0
        stats = self.solver.stats()
        x = np.asarray(sol["x"]).ravel()
        return {
            "x": x,
            "f": float(sol["f"]),
            "time_s": elapsed,
            "status": stats.get("return_status", "unknown"),
            "success": bool(stats.get("success", False)),
            "iterations": int(stats.get("iter_count", -1)),
        }


_CACHE: dict[Structure, OptimalNLP] = {}
_CACHE_SIZE = 16


def get_nlp(robot, st: Structure) -> tuple[OptimalNLP, bool]:
    """The NLP of a structure, built on first use (returns it and whether it was cached)."""
    if st in _CACHE:
        return _CACHE[st], True
    if len(_CACHE) >= _CACHE_SIZE:
        _CACHE.pop(next(iter(_CACHE)))
    nlp = OptimalNLP(robot, st)
    _CACHE[st] = nlp
    return nlp, False


def spline_path(
    problem,
    c_delta: np.ndarray,
    c_off: np.ndarray,
    samples: int | None = None,
    method: str = "optimal",
) -> PlannedPath:
    """The path of the optimal planner's variables, at the problem's samples."""
    delta_fn = SplineFunction(np.asarray(c_delta, dtype=float))
    offset_fn = OffsetFunction(np.asarray(c_off, dtype=float))

    def delta(uu, k):
        d = delta_fn(uu, k)
        return d if d.shape[1] == 3 else np.repeat(d, 3, axis=1)

    return offset_path(problem, method, sample_u(samples or problem.samples), offset_fn, delta)


def _seed_from_path(path: PlannedPath, n_delta: int, n_off: int, nd: int, problem):
    """Least-squares control points that reproduce a (greedy) path's Delta and offsets."""
    u = path.u
    b = bspline_basis(u, n_delta)
    d = path.deltas[:, :nd]
    c_delta = np.clip(np.linalg.lstsq(b, d, rcond=None)[0], *problem.delta_bounds)
    off = path.poses[:, :3] - nominal_poses(problem.start, problem.goal, u)[:, :3]
    phi = offset_basis(u, n_off)
    c_off = np.clip(
        np.linalg.lstsq(phi, off, rcond=None)[0],
        -problem.detour.max_offset,
        problem.detour.max_offset,
    )
    return c_delta, c_off


def plan_optimal(problem, objective: str | None = None) -> PlanResult:
    """Solve the optimal planner's NLP and certify its path; re-solve with added points if
    the dense re-check fails between samples."""
    t0 = time.perf_counter()
    opt = problem.optimal
    objective = objective or problem.objective
    method = "optimal" if objective == problem.objective else f"optimal_{objective}"
    feas = check_endpoints(problem, per_freedom=opt.delta_per_freedom)
    if feas.proven_infeasible:
        return infeasible_result(problem, method, feas, t0, {"objective": objective})
    nd = 3 if opt.delta_per_freedom else 1
    info: dict = {"objective": objective, "seed": opt.seed, "rounds": [], "seeds_tried": []}
    # the requested seed first; if IPOPT fails from the nominal seed, the greedy path's
    seeds = [opt.seed] + (["greedy"] if opt.seed == "nominal" else [])
    for seed in seeds:
        info["seeds_tried"].append(seed)
        c_delta, c_off = _seed(problem, seed, feas, nd)
        status, reason, path, cert, c_delta, c_off, points = _solve_rounds(
            problem, objective, method, c_delta, c_off, info
        )
        if status != "failed":
            break
    if status == "failed" and len(seeds) > 1:
        reason += f" (from each seed: {', '.join(seeds)})"
    if status == "failed" and not opt.delta_per_freedom:
        reason += "; a per-freedom Delta may get through: set optimal.delta_per_freedom: true"
    last = info["rounds"][-1]
    info.update(
        ipopt_status=last["ipopt_status"],
        iterations=sum(r["iterations"] for r in info["rounds"]),
        constraint_points=len(points),
        c_delta=np.asarray(c_delta).tolist(),
        c_off=np.asarray(c_off).tolist(),
    )
    return PlanResult(method, status, reason, path, cert, time.perf_counter() - t0, info)


def _seed(problem, seed: str, feas, nd: int) -> tuple[np.ndarray, np.ndarray]:
    """Initial control points. ``nominal``: no offset, and Delta blended linearly from the
    admissible Delta nearest the problem's at the start to the one at the goal (the
    problem's Delta itself where it works); ``greedy``: a least-squares fit to the greedy
    path (its best attempt when it fails)."""
    opt = problem.optimal
    if seed == "greedy":
        from hybrid_opt.planners.greedy import plan_greedy

        g = plan_greedy(problem)
        return _seed_from_path(
            g.path, opt.delta_control_points, opt.offset_control_points, nd, problem
        )
    ends = []
    for end in (feas.start, feas.goal):
        cand = end.feasible_deltas[:, :nd]
        ends.append(cand[np.argmin(np.linalg.norm(cand - problem.delta[:nd], axis=1))])
    w = np.linspace(0.0, 1.0, opt.delta_control_points)[:, None]
    c_delta = (1 - w) * ends[0][None, :] + w * ends[1][None, :]
    return c_delta, np.zeros((opt.offset_control_points, 3))


def _solve_rounds(problem, objective: str, method: str, c_delta, c_off, info: dict):
    """Solve, certify, add the points where the dense re-check fails, re-solve."""
    opt = problem.optimal
    points = sample_u(problem.samples)
    fp = robot_fingerprint(problem.robot)
    path = cert = None
    status, reason = "failed", ""
    for _ in range(opt.max_rounds):
        st = Structure(
            fp,
            tuple(np.round(points, 12)),
            opt.delta_control_points,
            opt.offset_control_points,
            opt.delta_per_freedom,
            objective,
            opt.max_iter,
        )
        nlp, cached = get_nlp(problem.robot, st)
        # warm start from the previous round's splines (the lifted Z follow from them)
        res = nlp.solve(problem, nlp.initial_x(c_delta, c_off))
        c_delta, c_off = nlp.unpack(res["x"])
        path = spline_path(problem, c_delta, c_off, method=method)
        cert, _ = certify(problem, path)
        info["rounds"].append(
            {
                "points": len(points),
                "ipopt_status": res["status"],
                "iterations": res["iterations"],
                "solve_time_s": res["time_s"],
                "build_time_s": 0.0 if cached else nlp.build_time_s,
                "certified": cert.certified,
            }
        )
        if cert.certified:
            status, reason = "certified", ""
            break
        if not res["success"]:
            sample_chk = check_poses(problem, *path.curve(points))
            viol = "; ".join(v.describe() for v in sample_chk.violations(points)[:3])
            status = "failed"
            reason = (
                f"IPOPT {res['status']} after {res['iterations']} iterations"
                + (f"; still violated: {viol}" if viol else "")
                + ("; dense re-check: " + cert.reason() if not cert.certified else "")
            )
            break
        new = [v.u_worst for v in cert.violations]
        status = "not_certified"
        reason = "dense re-check failed: " + cert.reason()
        points = np.unique(np.concatenate([points, np.round(new, 12)]))
    return status, reason, path, cert, c_delta, c_off, points


def bench_optimal(quick: bool = False) -> list[dict]:
    """Solve time of the paper's example at 101..801 samples, the NLP built once per size.

    Reports, per size: the build time, the best of three plans (IPOPT + certification) with
    the NLP reused, IPOPT's iterations, and the time per iteration; the growth of both with
    the number of samples, as ratios to 101 samples measured in this one run.
    """
    from hybrid_opt.bench import PROBLEMS
    from hybrid_opt.problem import load_problem

    base = load_problem(PROBLEMS / "paper.yaml")
    rows = []
    sizes = (101, 201) if quick else (101, 201, 401, 801)
    for n in sizes:
        pb = base.replace(samples=n)
        _CACHE.clear()
        first = plan_optimal(pb)  # builds the NLP
        best = None
        for _ in range(1 if quick else 3):
            t0 = time.perf_counter()
            r = plan_optimal(pb)  # reuses it
            elapsed = time.perf_counter() - t0
            if best is None or elapsed < best[0]:
                best = (elapsed, r)
        elapsed, r = best
        ipopt = sum(x["solve_time_s"] for x in r.info["rounds"])
        rows.append(
            {
                "samples": n,
                "build_s": first.info["rounds"][0]["build_time_s"],
                "plan_s": elapsed,
                "ipopt_s": ipopt,
                "iterations": r.info["iterations"],
                "per_iteration_s": ipopt / max(r.info["iterations"], 1),
                "rounds": len(r.info["rounds"]),
                "certified": r.certified,
            }
        )
    t0, it0 = rows[0]["plan_s"], rows[0]["per_iteration_s"]
    print("optimal planner, paper's example (NLP built once per size, then reused):")
    for row in rows:
        k = row["samples"] / rows[0]["samples"]
        print(
            f"  {row['samples']:4d} samples: build {row['build_s']:.3f} s; plan "
            f"{row['plan_s']:.3f} s = x{row['plan_s'] / t0:.2f} (IPOPT {row['ipopt_s']:.3f} s, "
            f"{row['iterations']} it, {row['per_iteration_s'] * 1e3:.1f} ms/it = "
            f"x{row['per_iteration_s'] / it0:.2f}) for x{k:.2f} samples; certified "
            f"{row['certified']} in {row['rounds']} round(s)"
        )
    return rows
