"""Plain interval enclosures (no derivatives) of the nine legs, mm, and of both determinants,
over boxes of poses and split factors: the pre-tests of the batched Delta proofs
(:mod:`hybrid_opt.certify._pose_batch`), written once for the interval back-ends (numpy's
:data:`~hybrid_opt.kinematics.INTERVAL_OPS`, or the symbolic one whose program is compiled,
:mod:`hybrid_opt.certify._box_kernels`)."""

from __future__ import annotations

from hybrid_opt.kinematics import (
    INTERVAL_OPS,
    VECTOR_OPS,
    Interval,
    concatenate,
    det3_columns,
    det6_laplace,
    hexapod_leg_vectors,
    split_pose,
    tripod_leg_vectors,
)

__all__ = ["leg_enclosure", "plain_kinematics"]

_plus, _sub, _dot = VECTOR_OPS.plus, VECTOR_OPS.sub, VECTOR_OPS.dot
_cross, _matvec = VECTOR_OPS.cross, VECTOR_OPS.matvec


def leg_enclosure(geo, pts: tuple, delta: tuple, ops=INTERVAL_OPS, join=concatenate) -> Interval:
    """The nine legs (9, M), mm, of :func:`~hybrid_opt.kinematics.inverse_kinematics` on
    intervals, without the rows of H and the columns of J_T: the same operations on the
    same operands, so the same enclosures (the tripod's rotation is the split's own
    ``R_AE``). ``ops`` and ``join`` are the interval back-end's (the numpy one, or the
    symbolic one that writes the program to compile)."""
    sp = split_pose(ops, geo, pts, delta)
    vec, _ = hexapod_leg_vectors(ops, geo, sp.p_a, sp.r_a)
    v = _sub(_matvec(sp.r_ae, ops.joints(geo.upper_joints)), ops.joints(geo.lower_joints))
    v = (v[0], v[1], _plus(v[2], sp.q_tri[0] + geo.h_tri))
    return join([ops.sqrt(_dot(vec, vec)), ops.sqrt(_dot(v, v))])


def plain_kinematics(
    geo, pts: tuple, delta: tuple, ops=INTERVAL_OPS, join=concatenate
) -> tuple[Interval, Interval, Interval]:
    """Plain interval enclosures of the nine legs (9, M), mm, and of ``det H`` (M,), mm^3,
    and ``det J_T`` (M,), mm^2, over the boxes.

    The legs and ``det J_T`` are :func:`~hybrid_opt.kinematics.inverse_kinematics`' own
    operations. ``det H`` is evaluated in a form equal to it in real arithmetic with less
    dependency: column i of H is ``[L_i ; (R_A a_i) x L_i] / l_i`` and
    ``(R_A a_i) x L_i = (R_A a_i) x (p_A - b_i)`` (the lever arm is part of ``L_i``), so
    ``det H = det [L_i ; (R_A a_i) x (p_A - b_i)] * prod_i 1 / l_i``. ``ops`` and ``join``
    as for :func:`leg_enclosure`."""
    sp = split_pose(ops, geo, pts, delta)
    vec, arm = hexapod_leg_vectors(ops, geo, sp.p_a, sp.r_a)
    hex_legs = ops.sqrt(_dot(vec, vec))
    moment = _cross(arm, _sub(sp.p_a, ops.joints(geo.base_joints)))
    inv = 1.0 / hex_legs
    scale = inv[0]
    for i in range(1, 6):
        scale = scale * inv[i]
    det_hex = det6_laplace([*vec, *moment]) * scale
    v, dv = tripod_leg_vectors(ops, geo, sp.q_tri)
    tri_legs = ops.sqrt(_dot(v, v))
    inv_t = 1.0 / tri_legs
    det_tri = det3_columns(
        [[c[j] for j in range(3)] for c in (_dot(v, dv[k]) * inv_t for k in range(3))]
    )
    return join([hex_legs, tri_legs]), det_hex, det_tri
