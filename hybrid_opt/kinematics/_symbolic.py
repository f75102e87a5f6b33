"""CasADi forms of :mod:`hybrid_opt.kinematics._model`, for the optimal planner.

The expressions are built by the same functions as the numpy ones, with CasADi ``SX``
scalars in place of arrays.
"""

from __future__ import annotations

import casadi as ca

from hybrid_opt.kinematics._joints import (
    Select,
    home_directions,
    joint_angle_cosines,
    pair_distances_sq,
)
from hybrid_opt.kinematics._loads import Load, static_leg_forces, statics_residual
from hybrid_opt.kinematics._model import Geometry, Ops, inverse_kinematics, rot_xyz

CASADI_OPS = Ops(sin=ca.sin, cos=ca.cos, sqrt=ca.sqrt, column=ca.DM)

#: the branching of the clearance's closest points in CasADi (if_else evaluates both sides;
#: the model guards its divisions)
CASADI_SELECT = Select(
    where=ca.if_else, clip01=lambda x: ca.fmin(ca.fmax(x, 0.0), 1.0), minimum=ca.fmin
)


def kinematics_expressions(geo: Geometry, pose: ca.SX, delta: ca.SX, trig: ca.SX | None = None):
    """Symbolic legs (9x1), ``det H`` and ``det J_T`` of a pose (6x1 SX) and delta (3x1 SX).

    ``trig`` (6x1 SX, optional): the cosines and sines of the pose's own angles,
    :func:`pose_trig_expressions`' order, taken in place of computing them (a caller with
    many Deltas per pose computes them once per pose; the other operations are the same)."""
    ops = CASADI_OPS if trig is None else _given_trig_ops(pose, trig)
    kin = inverse_kinematics(
        ops, geo, tuple(pose[k] for k in range(6)), tuple(delta[k] for k in range(3))
    )
    return ca.vertcat(kin.hex_legs, kin.tri_legs), kin.det_hex(), kin.det_tri()


def pose_trig_expressions(pose: ca.SX) -> ca.SX:
    """``(cos alpha, sin alpha, cos beta, sin beta, cos gamma, sin gamma)`` of a pose (6x1)."""
    return ca.vertcat(*(f(pose[3 + j]) for j in range(3) for f in (ca.cos, ca.sin)))


def _given_trig_ops(pose: ca.SX, trig: ca.SX) -> Ops:
    """:data:`CASADI_OPS` with the cosine and sine of each of the pose's angles (the symbol
    itself, not an expression of it) read from ``trig``."""
    angles = [pose[3 + j] for j in range(3)]

    def given(fn, offset: int):
        def f(x):
            for j, angle in enumerate(angles):
                if ca.is_equal(x, angle):
                    return trig[2 * j + offset]
            return fn(x)

        return f

    return Ops(sin=given(ca.sin, 1), cos=given(ca.cos, 0), sqrt=ca.sqrt, column=ca.DM)


def kinematics_function(geo: Geometry, det_hex_home: float, det_tri_home: float) -> ca.Function:
    """A CasADi function ``(pose[6], delta[3]) -> (legs[9], det_hex_ratio, det_tri_ratio)``.

    Units: mm and rad in, mm out; the ratios are dimensionless.
    """
    pose = ca.SX.sym("pose", 6)
    delta = ca.SX.sym("delta", 3)
    legs, dh, dt = kinematics_expressions(geo, pose, delta)
    return ca.Function(
        "hybrid_ik",
        [pose, delta],
        [legs, dh / det_hex_home, dt / det_tri_home],
        ["pose", "delta"],
        ["legs", "det_hex_ratio", "det_tri_ratio"],
    )


def leg_derivatives_function(geo: Geometry) -> ca.Function:
    """``(q[9], dq[9], ddq[9]) -> (l[9], dl[9], ddl[9])``: legs along a path and their exact
    derivatives by the chain rule, ``q = [pose, delta]`` and its derivatives in the path
    parameter; ``dl = J dq``, ``ddl = dq^T (d2 l / dq2) dq + J ddq``. Inputs may hold M columns
    (CasADi maps the function over them)."""
    q, dq, ddq = ca.SX.sym("q", 9), ca.SX.sym("dq", 9), ca.SX.sym("ddq", 9)
    legs, _, _ = kinematics_expressions(geo, q[0:6], q[6:9])
    dl = ca.jtimes(legs, q, dq)
    ddl = ca.jtimes(dl, q, dq) + ca.jtimes(legs, q, ddq)
    return ca.Function(
        "leg_derivatives", [q, dq, ddq], [legs, dl, ddl], ["q", "dq", "ddq"], ["l", "dl", "ddl"]
    )


def leg_derivatives3_function(geo: Geometry) -> ca.Function:
    """``(q[9], dq[9], ddq[9], dddq[9]) -> (l, dl, ddl, dddl)``, each [9]: as
    :func:`leg_derivatives_function` plus the third derivative in the path parameter (the
    jerk stage, :mod:`hybrid_opt.timing._jerk`), ``dddl = d(ddl)/dq dq + d(ddl)/d(dq) ddq +
    d(ddl)/d(ddq) dddq`` by the chain rule; mm per unit of the parameter cubed."""
    q, dq, ddq = ca.SX.sym("q", 9), ca.SX.sym("dq", 9), ca.SX.sym("ddq", 9)
    dddq = ca.SX.sym("dddq", 9)
    legs, _, _ = kinematics_expressions(geo, q[0:6], q[6:9])
    dl = ca.jtimes(legs, q, dq)
    ddl = ca.jtimes(dl, q, dq) + ca.jtimes(legs, q, ddq)
    dddl = ca.jtimes(ddl, q, dq) + ca.jtimes(ddl, dq, ddq) + ca.jtimes(ddl, ddq, dddq)
    return ca.Function(
        "leg_derivatives3",
        [q, dq, ddq, dddq],
        [legs, dl, ddl, dddl],
        ["q", "dq", "ddq", "dddq"],
        ["l", "dl", "ddl", "dddl"],
    )


def joints_function(geo: Geometry) -> ca.Function:
    """``(pose[6], delta[3]) -> (cos_angle[18], distance_sq[18])``: the joint angles'
    cosines (dimensionless, 1 at home; order of
    :data:`~hybrid_opt.kinematics._joints.JOINT_NAMES`) and the squared axis distances of
    the leg pairs (mm^2; order of :data:`~hybrid_opt.kinematics._joints.PAIRS`).

    For the optimal planner's constraints ``cos_angle >= cos(max_angle)`` and ``distance_sq
    >= (diameter + margins.clearance)^2`` at its collocation points: the cosines are smooth;
    the squared distance is exact (the closest points by :func:`~hybrid_opt.kinematics.
    _joints.segment_distance_sq`, branches by ``if_else``) and continuously differentiable
    wherever the two legs are not parallel, its second derivatives jumping where the closest
    points move between the interior and an end of a leg. Between the collocation points
    the proof over u bounds both (:func:`~hybrid_opt.kinematics._joints.
    pair_distance_enclosure`).
    """
    pose, delta = ca.SX.sym("pose", 6), ca.SX.sym("delta", 3)
    kin = inverse_kinematics(
        CASADI_OPS, geo, tuple(pose[k] for k in range(6)), tuple(delta[k] for k in range(3))
    )
    cosines = joint_angle_cosines(CASADI_OPS, geo, kin, home_directions(geo))
    hexapod, tripod = pair_distances_sq(CASADI_OPS, CASADI_SELECT, geo, kin)
    return ca.Function(
        "joints",
        [pose, delta],
        [ca.vertcat(*cosines), ca.vertcat(hexapod, tripod)],
        ["pose", "delta"],
        ["cos_angle", "distance_sq"],
    )


def statics_function(geo: Geometry, load: Load) -> ca.Function:
    """``(pose[6], delta[3], f[9]) -> residual[9]``: ``H f_hex - W_A`` (N; N mm) and
    ``J_T^T f_tri - J_E^T W_E`` under ``load`` (its constants built in); zero exactly at the
    static leg forces f (N, compression positive)."""
    pose, delta, f = ca.SX.sym("pose", 6), ca.SX.sym("delta", 3), ca.SX.sym("f", 9)
    p = tuple(pose[k] for k in range(6))
    kin = inverse_kinematics(CASADI_OPS, geo, p, tuple(delta[k] for k in range(3)))
    res = statics_residual(CASADI_OPS, geo, kin, p, load, [f[k] for k in range(9)])
    return ca.Function(
        "statics", [pose, delta, f], [ca.vertcat(*res)], ["pose", "delta", "f"], ["residual"]
    )


def _mat(rows) -> ca.SX:
    return ca.vertcat(
        *[ca.horzcat(*[ca.SX(x) if isinstance(x, float) else x for x in r]) for r in rows]
    )


def _vec(v) -> ca.SX:
    return ca.vertcat(*[ca.SX(x) if isinstance(x, float) else x for x in v])


def dynamic_forces_function(geo: Geometry, load: Load) -> ca.Function:
    """``(q[9], qd[9], qdd[9]) -> f[9]``: the leg forces (N, compression positive) of a
    moving load, ``q = [pose, delta]`` (mm, rad) and its first and second time derivatives.

    Each body (massless legs; frictionless joints) needs the support wrench ``F = 1e-3 m (a -
    g)`` (N), ``M = 1e-3 (I w' + w x I w) + (c - p) x F`` (N mm) about its frame's centre p,
    with its centre of mass c, acceleration a, angular velocity w and acceleration w' (base
    axes; I in base axes) from the chain rule of the model's split; the forces then follow as
    for a static load (:func:`~hybrid_opt.kinematics.static_leg_forces`). With qd = qdd = 0
    they are the static forces.
    """
    q, qd, qdd = ca.SX.sym("q", 9), ca.SX.sym("qd", 9), ca.SX.sym("qdd", 9)
    pose = tuple(q[k] for k in range(6))
    kin = inverse_kinematics(CASADI_OPS, geo, pose, tuple(q[6 + k] for k in range(3)))
    sp = kin.split
    r_e = _mat(rot_xyz(CASADI_OPS, pose[3], pose[4], pose[5]))
    r_a = _mat(sp.r_a)
    tool = ca.DM(list(map(float, geo.tool_offset)))
    p_tool = ca.vertcat(
        pose[0] + float(tool[0]),
        pose[1] + float(tool[1]),
        pose[2] + (geo.h_hex + geo.h_tri + float(tool[2])),
    )
    centres = {"E": p_tool - ca.mtimes(r_e, tool), "A": _vec(sp.p_a)}
    rotations = {"E": r_e, "A": r_a}

    def rate(expr):
        return ca.jtimes(expr, q, qd)

    def accel(expr):
        first = rate(expr)
        return ca.jtimes(first, q, qd) + ca.jtimes(expr, q, qdd)

    g = ca.DM(list(map(float, load.gravity)))
    wrenches = {}
    for frame in ("A", "E"):
        rot, centre = rotations[frame], centres[frame]
        r_dot = ca.reshape(rate(ca.vec(rot)), 3, 3)
        w_hat = ca.mtimes(r_dot, rot.T)
        w = ca.vertcat(w_hat[2, 1], w_hat[0, 2], w_hat[1, 0])
        w_dot = ca.jtimes(w, q, qd) + ca.jtimes(w, qd, qdd)
        force, moment = ca.SX.zeros(3), ca.SX.zeros(3)
        for body in load.bodies:
            if body.frame != frame or body.mass == 0.0:
                continue
            c = centre + ca.mtimes(rot, ca.DM(list(map(float, body.com))))
            f_body = 1e-3 * body.mass * (accel(c) - g)
            inertia = ca.mtimes(ca.mtimes(rot, ca.DM(body.inertia)), rot.T)
            spin = ca.mtimes(inertia, w_dot) + ca.cross(w, ca.mtimes(inertia, w))
            force = force + f_body
            moment = moment + 1e-3 * spin + ca.cross(c - centre, f_body)
        wrenches[frame] = (tuple(force[k] for k in range(3)), tuple(moment[k] for k in range(3)))
    forces = static_leg_forces(CASADI_OPS, geo, kin, pose, load, wrenches)
    return ca.Function(
        "dynamic_forces", [q, qd, qdd], [ca.vertcat(*forces)], ["q", "qd", "qdd"], ["f"]
    )
