"""The one definition of the hybrid robot's kinematics, written once for two back-ends.

Every quantity of docs/model.md (the split of a pose between hexapod and tripod, the nine leg
lengths, the hexapod matrix H of paper eq. 11 and the tripod Jacobian J_T) is written here
component by component, on scalars that are either numpy arrays of shape (N,) (a batch of
poses, see :mod:`hybrid_opt.kinematics._numeric`) or CasADi ``SX`` scalars (see
:mod:`hybrid_opt.kinematics._symbolic`). The two public forms therefore cannot drift apart.
Quantities of the legs carry the legs along a first axis (numpy (6, N) or (3, N); CasADi a
6x1 or 3x1 SX), so one expression serves all legs of a mechanism.

Vectors are tuples of three scalars, 3x3 matrices are tuples of three row tuples. Lengths
are in mm, angles in rad.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import numpy as np

Scalar = Any  # numpy array of shape (N,) or a CasADi SX scalar
Vec = tuple[Scalar, Scalar, Scalar]
Mat = tuple[Vec, Vec, Vec]


@dataclass(frozen=True)
class Ops:
    """The elementary functions of a back-end (numpy or CasADi)."""

    sin: Any
    cos: Any
    sqrt: Any
    column: Any  # np.ndarray (m,) -> a constant over m legs
    #: compute the determinant's minors stacked, a few array operations on gathered rows
    #: (the interval back-ends, whose cost is per operation); numpy batches are faster
    #: minor by minor (gathering copies (20, N) arrays: 25 % slower at 200,000 poses)
    stacked: bool = False

    def joints(self, rows: np.ndarray) -> Vec:
        """Joint positions (m, 3) as three constants over the m legs; 0.0 for a zero column."""
        out = []
        for k in range(3):
            col = np.asarray(rows[:, k], dtype=float)
            out.append(0.0 if not np.any(col) else self.column(col))
        return (out[0], out[1], out[2])


NUMPY_OPS = Ops(sin=np.sin, cos=np.cos, sqrt=np.sqrt, column=lambda c: c[:, None])


@dataclass(frozen=True)
class Geometry:
    """The constant geometry the kinematics needs, in mm.

    Attributes
    ----------
    base_joints : np.ndarray, shape (6, 3)
        Hexapod base joints ``b_i`` in the base frame.
    platform_joints : np.ndarray, shape (6, 3)
        Hexapod platform joints ``a_i`` in platform A's frame.
    h_hex : float
        Height of platform A's centre above the base at home.
    lower_joints : np.ndarray, shape (3, 3)
        Tripod lower joints ``c_j`` in platform A's frame.
    upper_joints : np.ndarray, shape (3, 3)
        Tripod upper joints ``e_j`` in platform E's frame.
    h_tri : float
        Height of E's centre above A's centre at home.
    tool_offset : np.ndarray, shape (3,)
        End-effector point in E's frame.
    """

    base_joints: np.ndarray
    platform_joints: np.ndarray
    h_hex: float
    lower_joints: np.ndarray
    upper_joints: np.ndarray
    h_tri: float
    tool_offset: np.ndarray


# --- small algebra on component tuples -------------------------------------------------------


def _is_const(a, value: float) -> bool:
    return isinstance(a, float) and a == value


def _mul(a: Scalar, b: Scalar) -> Scalar:
    """``a * b``, skipping work when either is the literal 0.0 or 1.0 (joints at z = 0...)."""
    if _is_const(a, 0.0) or _is_const(b, 0.0):
        return 0.0
    if _is_const(a, 1.0):
        return b
    if _is_const(b, 1.0):
        return a
    return a * b


def _plus(a: Scalar, b: Scalar) -> Scalar:
    if _is_const(a, 0.0):
        return b
    if _is_const(b, 0.0):
        return a
    return a + b


def _minus(a: Scalar, b: Scalar) -> Scalar:
    if _is_const(b, 0.0):
        return a
    if _is_const(a, 0.0):
        return -b
    return a - b


def _add(u: Vec, v: Vec) -> Vec:
    return (_plus(u[0], v[0]), _plus(u[1], v[1]), _plus(u[2], v[2]))


def _sub(u: Vec, v: Vec) -> Vec:
    return (_minus(u[0], v[0]), _minus(u[1], v[1]), _minus(u[2], v[2]))


def _dot(u: Vec, v: Vec) -> Scalar:
    return _plus(_plus(_mul(u[0], v[0]), _mul(u[1], v[1])), _mul(u[2], v[2]))


def _cross(u: Vec, v: Vec) -> Vec:
    return (
        _minus(_mul(u[1], v[2]), _mul(u[2], v[1])),
        _minus(_mul(u[2], v[0]), _mul(u[0], v[2])),
        _minus(_mul(u[0], v[1]), _mul(u[1], v[0])),
    )


def _matvec(m: Mat, v: Vec) -> Vec:
    return (_dot(m[0], v), _dot(m[1], v), _dot(m[2], v))


#: the model's vector operations, for any scalar type the model runs on (numpy arrays, CasADi
#: SX, intervals and duals): for code of other stages that builds enclosures from the same
#: expressions as the model (:mod:`hybrid_opt.certify._pose_batch`)
VECTOR_OPS = SimpleNamespace(plus=_plus, sub=_sub, dot=_dot, cross=_cross, matvec=_matvec)


def _transpose(m: Mat) -> Mat:
    return (
        (m[0][0], m[1][0], m[2][0]),
        (m[0][1], m[1][1], m[2][1]),
        (m[0][2], m[1][2], m[2][2]),
    )


def matmul(a: Mat, b: Mat) -> Mat:
    bt = _transpose(b)
    r0, r1, r2 = ((_dot(row, bt[0]), _dot(row, bt[1]), _dot(row, bt[2])) for row in a)
    return (r0, r1, r2)


def _const(v: np.ndarray) -> Vec:
    return (float(v[0]), float(v[1]), float(v[2]))


def rot_x(ops: Ops, a: Scalar) -> Mat:
    """Rotation about x by ``a`` rad."""
    c, s = ops.cos(a), ops.sin(a)
    return ((1.0, 0.0, 0.0), (0.0, c, -s), (0.0, s, c))


def rot_y(ops: Ops, b: Scalar) -> Mat:
    """Rotation about y by ``b`` rad."""
    c, s = ops.cos(b), ops.sin(b)
    return ((c, 0.0, s), (0.0, 1.0, 0.0), (-s, 0.0, c))


def rot_xyz(ops: Ops, a: Scalar, b: Scalar, g: Scalar) -> Mat:
    """``Rx(a) @ Ry(b) @ Rz(g)`` written out (docs/model.md's Euler convention)."""
    ca, sa = ops.cos(a), ops.sin(a)
    cb, sb = ops.cos(b), ops.sin(b)
    cg, sg = ops.cos(g), ops.sin(g)
    return (
        (cb * cg, -cb * sg, sb),
        (ca * sg + sa * sb * cg, ca * cg - sa * sb * sg, -sa * cb),
        (sa * sg - ca * sb * cg, sa * cg + ca * sb * sg, ca * cb),
    )


# --- the model --------------------------------------------------------------------------------


@dataclass(frozen=True)
class Split:
    """A pose split between the tripod and the hexapod (docs/model.md, "Redundancy")."""

    q_tri: Vec  # (z_T mm, alpha_T rad, beta_T rad)
    p_a: Vec  # platform A centre in the base frame, mm
    r_a: Mat  # platform A orientation in the base frame
    r_ae: Mat  # E's orientation relative to A


def tripod_q(pose: tuple, delta: Vec) -> Vec:
    """The tripod's share ``q_T = ((1 - Dz) z, (1 - Da) alpha, (1 - Db) beta)``."""
    return ((1.0 - delta[0]) * pose[2], (1.0 - delta[1]) * pose[3], (1.0 - delta[2]) * pose[4])


def split_pose(ops: Ops, geo: Geometry, pose: tuple, delta: Vec) -> Split:
    """Split an end-effector pose between tripod and hexapod; the hexapod is solved exactly.

    ``pose`` is ``(x, y, z, alpha, beta, gamma)`` relative to home (mm, rad), ``delta`` the
    split factor per freedom (z, alpha, beta).
    """
    q = tripod_q(pose, delta)
    r_e = rot_xyz(ops, pose[3], pose[4], pose[5])
    r_ae = matmul(rot_x(ops, q[1]), rot_y(ops, q[2]))
    r_a = matmul(r_e, _transpose(r_ae))
    tool = _const(geo.tool_offset)
    p_tool = (
        _plus(pose[0], tool[0]),
        _plus(pose[1], tool[1]),
        pose[2] + (geo.h_hex + geo.h_tri + tool[2]),
    )
    # T_BA = T_tool @ inv(T_AE @ Trans(tool)):  p_A = p_tool - R_A (p_AE + R_AE tool)
    r_ae_tool = _matvec(r_ae, tool)
    p_ae_tool = (r_ae_tool[0], r_ae_tool[1], _plus(r_ae_tool[2], q[0] + geo.h_tri))
    p_a = _sub(p_tool, _matvec(r_a, p_ae_tool))
    return Split(q_tri=q, p_a=p_a, r_a=r_a, r_ae=r_ae)


def hexapod_leg_vectors(ops: Ops, geo: Geometry, p_a: Vec, r_a: Mat) -> tuple[Vec, Vec]:
    """Leg vectors ``L_i = p_A + R_A a_i - b_i`` and lever arms ``R_A a_i`` (mm), all six legs.

    Each component holds the six legs at once (numpy: shape (6, N); CasADi: a 6x1 SX).
    """
    arm = _matvec(r_a, ops.joints(geo.platform_joints))
    return _sub(_add(p_a, arm), ops.joints(geo.base_joints)), arm


def tripod_leg_vectors(ops: Ops, geo: Geometry, q: Vec) -> tuple[Vec, Mat]:
    """Tripod leg vectors in A's frame and their derivatives with respect to ``q_T``.

    Returns ``v_j = T_AE(q) e_j - c_j`` (components over the three legs) and the three
    derivatives ``(dv/dz_T, dv/dalpha_T, dv/dbeta_T)``.
    """
    ca, sa = ops.cos(q[1]), ops.sin(q[1])
    cb, sb = ops.cos(q[2]), ops.sin(q[2])
    rx = rot_x(ops, q[1])
    ry = rot_y(ops, q[2])
    drx = ((0.0, 0.0, 0.0), (0.0, -sa, -ca), (0.0, ca, -sa))
    dry = ((-sb, 0.0, cb), (0.0, 0.0, 0.0), (-cb, 0.0, -sb))
    e = ops.joints(geo.upper_joints)
    c = ops.joints(geo.lower_joints)
    re = _matvec(matmul(rx, ry), e)
    v = _sub(re, c)
    v = (v[0], v[1], _plus(v[2], q[0] + geo.h_tri))
    dv = ((0.0, 0.0, 1.0), _matvec(matmul(drx, ry), e), _matvec(matmul(rx, dry), e))
    return v, dv


@dataclass(frozen=True)
class Kinematics:
    """Everything inverse kinematics gives for a pose, as component expressions.

    Attributes
    ----------
    split : Split
    hex_legs, tri_legs : Scalar
        Lengths of legs 1-6 and 7-9 (mm), each over its legs.
    hex_rows : list
        The six rows of H, each over the six legs: column i of H is ``[s_i ; (R_A a_i) x s_i]``.
    tri_columns : list
        The three columns of ``J_T = d(l7, l8, l9) / d(z_T, alpha_T, beta_T)``, each over legs.
    hex_vectors, tri_vectors : Vec or None
        The leg vectors ``L_i = p_A + R_A a_i - b_i`` (base frame) and ``v_j = T_AE e_j - c_j``
        (A's frame), mm, each component over its legs: kept for the joint angles and the
        leg pairs (None where a Kinematics is built by hand).
    """

    split: Split
    hex_legs: Scalar
    tri_legs: Scalar
    hex_rows: list
    tri_columns: list
    stacked: bool = False  # the back-end's :attr:`Ops.stacked`
    hex_vectors: Vec | None = None
    tri_vectors: Vec | None = None

    def det_hex(self) -> Scalar:
        """``det H``, mm^3 (the three moment rows of H are in mm); computed once (the
        ratio and the force solve both use it)."""
        if "_det_hex" not in self.__dict__:
            if self.stacked:
                det = det6_laplace(list(self.hex_rows))
            else:
                det = det6_laplace([[row[c] for c in range(6)] for row in self.hex_rows])
            object.__setattr__(self, "_det_hex", det)
        return self.__dict__["_det_hex"]

    def map_scalars(self, fn) -> Kinematics:
        """The same kinematics with ``fn`` applied to every scalar (for example the value part
        of interval duals: an enclosure of every quantity without its derivatives), and to
        the determinants computed so far. ``fn`` is applied once per distinct object, so a
        quantity held twice stays one object (a square stays a square)."""
        seen: dict[int, Any] = {}

        def f(x):
            if isinstance(x, tuple | list):
                return type(x)(f(y) for y in x)
            if isinstance(x, float | int):
                return x
            key = id(x)
            if key not in seen:
                seen[key] = fn(x)
            return seen[key]

        sp = self.split
        out = Kinematics(
            split=Split(q_tri=f(sp.q_tri), p_a=f(sp.p_a), r_a=f(sp.r_a), r_ae=f(sp.r_ae)),
            hex_legs=f(self.hex_legs),
            tri_legs=f(self.tri_legs),
            hex_rows=f(self.hex_rows),
            tri_columns=f(self.tri_columns),
            stacked=self.stacked,
            hex_vectors=None if self.hex_vectors is None else f(self.hex_vectors),
            tri_vectors=None if self.tri_vectors is None else f(self.tri_vectors),
        )
        for name in ("_det_hex", "_det_tri"):
            if name in self.__dict__:
                object.__setattr__(out, name, f(self.__dict__[name]))
        return out

    def det_tri(self) -> Scalar:
        """``det J_T``, mm^2 (J_T maps (mm, rad, rad) to mm); computed once."""
        if "_det_tri" not in self.__dict__:
            det = det3_columns([[col[j] for j in range(3)] for col in self.tri_columns])
            object.__setattr__(self, "_det_tri", det)
        return self.__dict__["_det_tri"]


def inverse_kinematics(ops: Ops, geo: Geometry, pose: tuple, delta: Vec) -> Kinematics:
    """Leg lengths, H's rows and J_T's columns of a pose split by ``delta``."""
    sp = split_pose(ops, geo, pose, delta)
    vec, arm = hexapod_leg_vectors(ops, geo, sp.p_a, sp.r_a)
    hex_legs = ops.sqrt(_dot(vec, vec))
    inv = 1.0 / hex_legs
    s = (vec[0] * inv, vec[1] * inv, vec[2] * inv)
    m = _cross(arm, s)
    v, dv = tripod_leg_vectors(ops, geo, sp.q_tri)
    tri_legs = ops.sqrt(_dot(v, v))
    inv_t = 1.0 / tri_legs
    cols = [_dot(v, dv[k]) * inv_t for k in range(3)]
    return Kinematics(
        split=sp,
        hex_legs=hex_legs,
        tri_legs=tri_legs,
        hex_rows=[*s, *m],
        tri_columns=cols,
        stacked=ops.stacked,
        hex_vectors=vec,
        tri_vectors=v,
    )


def _perm_sign(perm: tuple[int, ...]) -> int:
    sign, seen = 1, list(perm)
    for i in range(len(seen)):
        while seen[i] != i:
            j = seen[i]
            seen[i], seen[j] = seen[j], seen[i]
            sign = -sign
    return sign


def _laplace_indices():
    """Index arrays of the generalised Laplace expansion of a 6x6 determinant along its
    first three rows: the 15 column pairs (a < b) of the 2x2 minors, for each of the 20
    column triples (a < b < c) the pairs (b, c), (a, c), (a, b), the triple's complement
    among the 20 and the sign of the permutation ``triple + complement``."""
    pairs = [(a, b) for a in range(6) for b in range(a + 1, 6)]
    triples = [(a, b, c) for a in range(6) for b in range(a + 1, 6) for c in range(b + 1, 6)]
    pair_at = {p: k for k, p in enumerate(pairs)}
    triple_at = {t: k for k, t in enumerate(triples)}
    out = {
        "pair_a": [a for a, _ in pairs],
        "pair_b": [b for _, b in pairs],
        "ta": [t[0] for t in triples],
        "tb": [t[1] for t in triples],
        "tc": [t[2] for t in triples],
        "bc": [pair_at[(t[1], t[2])] for t in triples],
        "ac": [pair_at[(t[0], t[2])] for t in triples],
        "ab": [pair_at[(t[0], t[1])] for t in triples],
        "rest": [],
        "sign": [],
    }
    for t in triples:
        rest = tuple(c for c in range(6) if c not in t)
        out["rest"].append(triple_at[rest])
        out["sign"].append(_perm_sign(t + rest))
    return out


_LAPLACE = _laplace_indices()


def _minors3(r0, r1, r2):
    """The 20 3x3 minors of a 3 x 6 block given as three rows over the six columns (each
    indexable by a list of columns: numpy/interval arrays with columns along axis 0, or a
    6x1 CasADi SX), from its 15 shared 2x2 minors; stacked along the first axis."""
    ix = _LAPLACE
    m2 = r1[ix["pair_a"]] * r2[ix["pair_b"]] - r1[ix["pair_b"]] * r2[ix["pair_a"]]
    return r0[ix["ta"]] * m2[ix["bc"]] - r0[ix["tb"]] * m2[ix["ac"]] + r0[ix["tc"]] * m2[ix["ab"]]


def _minors3_entries(rows: list) -> list:
    """:func:`_minors3` of a block given entry by entry (``rows[r][c]`` scalars), minor by
    minor in the same order and with the same operations."""
    r0, r1, r2 = rows
    ix = _LAPLACE
    m2 = [r1[a] * r2[b] - r1[b] * r2[a] for a, b in zip(ix["pair_a"], ix["pair_b"], strict=True)]
    return [
        r0[a] * m2[bc] - r0[b] * m2[ac] + r0[c] * m2[ab]
        for a, b, c, bc, ac, ab in zip(
            ix["ta"], ix["tb"], ix["tc"], ix["bc"], ix["ac"], ix["ab"], strict=True
        )
    ]


def det6_laplace(rows: list) -> Scalar:
    """Determinant of a 6x6 matrix given as its six rows: each either indexable by a list of
    columns (a numpy or interval array with the columns along axis 0, a 6x1 CasADi SX: the
    minors are computed stacked) or a list of six entries (minor by minor).

    Generalised Laplace expansion along the first three rows, with shared 2x2 minors: about
    330 operations instead of the ~2,000 of a cofactor expansion. Both forms do the same
    operations in the same order (numpy results bitwise equal). In CasADi every operation
    is paid again in each derivative, and on numpy batches it is faster than LAPACK's
    batched LU (176 against 276 ns per matrix, and exact to 5e-15).
    """
    ix = _LAPLACE
    if isinstance(rows[0], list):
        top, bottom = _minors3_entries(rows[:3]), _minors3_entries(rows[3:])
        terms = [t * bottom[r] for t, r in zip(top, ix["rest"], strict=True)]
    else:
        terms = _minors3(*rows[:3]) * _minors3(*rows[3:])[ix["rest"]]
    total = 0.0
    for k, sign in enumerate(ix["sign"]):
        total = total + terms[k] if sign > 0 else total - terms[k]
    return total


def det3_columns(cols: list) -> Scalar:
    """Determinant of a 3x3 matrix given as three columns of three scalars (triple product)."""
    return _dot(cols[0], _cross(cols[1], cols[2]))
