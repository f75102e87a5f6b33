"""CasADi forms of :mod:`hybrid_opt.kinematics._model`, for the optimal planner.

The expressions are built by the same functions as the numpy ones, with CasADi ``SX``
scalars in place of arrays.
"""

from __future__ import annotations

import casadi as ca

from hybrid_opt.kinematics._loads import Load, statics_residual
from hybrid_opt.kinematics._model import Geometry, Ops, inverse_kinematics

CASADI_OPS = Ops(sin=ca.sin, cos=ca.cos, sqrt=ca.sqrt, column=ca.DM)


def kinematics_expressions(geo: Geometry, pose: ca.SX, delta: ca.SX):
    """Symbolic legs (9x1), ``det H`` and ``det J_T`` of a pose (6x1 SX) and delta (3x1 SX)."""
    kin = inverse_kinematics(
        CASADI_OPS, geo, tuple(pose[k] for k in range(6)), tuple(delta[k] for k in range(3))
    )
    return ca.vertcat(kin.hex_legs, kin.tri_legs), kin.det_hex(), kin.det_tri()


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
