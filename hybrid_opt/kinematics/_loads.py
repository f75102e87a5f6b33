"""The load the robot carries: rigid bodies, gravity and an external wrench, and the static
actuator forces it needs, written once for every back-end (numpy, CasADi, intervals).

Units: mass kg, force N, moment N mm, inertia kg mm^2, gravity mm/s^2, lengths mm. A leg's
force ``f_k`` (N) is axial, positive in compression (the leg pushes its two joints apart).

For a body of mass m with its centre of mass at c, held still under gravity g, the wrench its
support must apply about a point p is ``F = -1e-3 m g`` (1e-3: kg mm/s^2 to N) and
``M = (c - p) x F``. ``W_E`` (about E's centre) is the support wrench of the bodies carried by
E (platform E and the payload) less the external wrench moved to E's centre; ``W_A`` (about
A's centre) is A's own support wrench plus ``W_E`` moved to A's centre. Then

- hexapod: ``H f_hex = W_A`` (H's column i is ``[s_i ; (R_A a_i) x s_i]``), solved by Cramer's
  rule with the model's division-free determinant, ``f_i = det H_i(W_A) / det H``;
- tripod: ``J_T^T f_tri = J_E^T W_E``, with ``J_E`` (6x3) the twist of E (velocity of its
  centre; angular velocity; base axes) per unit rate of ``(z_T, alpha_T, beta_T)``, A held
  still: ``J_E^T W_E = (F_E . R_A e_z, M_E . R_A e_x, M_E . R_A Rx(alpha_T) e_y)``.

The legs are massless and the joints frictionless. Inertia enters only a moving load (the
timed motion); the static forces need the masses, centres of mass, gravity and the wrench.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from hybrid_opt.kinematics._intervals import concatenate
from hybrid_opt.kinematics._model import (
    _LAPLACE,
    Geometry,
    Kinematics,
    Ops,
    _add,
    _cross,
    _dot,
    _matvec,
    det3_columns,
    det6_laplace,
    rot_x,
    rot_xyz,
)

__all__ = ["Body", "Load", "static_leg_forces", "statics_residual", "support_wrenches"]

#: kg mm/s^2 in N
_NEWTON = 1e-3


def _vector(name: str, value, n: int = 3) -> np.ndarray:
    arr = np.array(value, dtype=float).reshape(-1)
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: must be {n} finite numbers")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class Body:
    """A rigid body of the load.

    Attributes
    ----------
    frame : str
        ``"A"`` (platform A, with the tripod's fixed parts) or ``"E"`` (platform E, or the
        payload it carries).
    mass : float
        kg, >= 0.
    com : np.ndarray, shape (3,)
        Centre of mass in the body's frame from its centre, mm.
    inertia : np.ndarray, shape (3, 3)
        About the centre of mass, body axes, kg mm^2 (symmetric, positive semi-definite).
    """

    frame: str
    mass: float
    com: np.ndarray = field(default_factory=lambda: np.zeros(3))
    inertia: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))

    def __post_init__(self):
        if self.frame not in ("A", "E"):
            raise ValueError(f"Body.frame: must be 'A' or 'E', got {self.frame!r}")
        mass = float(self.mass)
        if not np.isfinite(mass) or mass < 0:
            raise ValueError(f"Body.mass: must be a finite number >= 0 kg, got {self.mass!r}")
        object.__setattr__(self, "mass", mass)
        object.__setattr__(self, "com", _vector("Body.com", self.com))
        inertia = np.array(self.inertia, dtype=float)
        if inertia.shape == (3,):
            inertia = np.diag(inertia)
        if inertia.shape != (3, 3) or not np.all(np.isfinite(inertia)):
            raise ValueError("Body.inertia: must be 3 finite numbers or a 3x3 matrix")
        inertia.setflags(write=False)
        object.__setattr__(self, "inertia", inertia)


@dataclass(frozen=True, eq=False)
class Load:
    """Everything the actuators carry: bodies, gravity and a constant external wrench.

    Attributes
    ----------
    bodies : tuple of Body
    gravity : np.ndarray, shape (3,)
        mm/s^2, base frame (``[0, 0, -9810]`` on Earth with z up).
    wrench : np.ndarray, shape (6,)
        ``[Fx, Fy, Fz, Mx, My, Mz]`` applied to the payload at the tool point, N and N mm,
        base axes (a process force).
    """

    bodies: tuple[Body, ...] = ()
    gravity: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, -9810.0]))
    wrench: np.ndarray = field(default_factory=lambda: np.zeros(6))

    def __post_init__(self):
        object.__setattr__(self, "bodies", tuple(self.bodies))
        object.__setattr__(self, "gravity", _vector("Load.gravity", self.gravity))
        object.__setattr__(self, "wrench", _vector("Load.wrench", self.wrench, 6))

    def statics_key(self) -> tuple[float, ...]:
        """What the static forces depend on, as 17 floats: per frame (A, E) the total mass
        (kg) and first moment ``sum m c`` (kg mm), then gravity (3) and the wrench (6).
        Hashable: a key of the optimal planner's NLP structure."""
        out: list[float] = []
        for frame in ("A", "E"):
            mass, first = self.lumped(frame)
            out += [mass, *(float(x) for x in first)]
        return (*out, *(float(g) for g in self.gravity), *(float(w) for w in self.wrench))

    @staticmethod
    def from_statics_key(key) -> Load:
        """A load with the same static forces as the one whose :meth:`statics_key` is
        ``key`` (each frame's bodies lumped into one; no inertia)."""
        bodies = []
        for k, frame in ((0, "A"), (4, "E")):
            mass, first = key[k], np.asarray(key[k + 1 : k + 4], dtype=float)
            if mass > 0:
                bodies.append(Body(frame, mass, first / mass))
        return Load(tuple(bodies), np.asarray(key[8:11]), np.asarray(key[11:17]))

    def lumped(self, frame: str) -> tuple[float, np.ndarray]:
        """The bodies of one frame lumped: total mass (kg) and ``sum m c`` (kg mm)."""
        mass = sum(b.mass for b in self.bodies if b.frame == frame)
        moment = sum((b.mass * b.com for b in self.bodies if b.frame == frame), np.zeros(3))
        return float(mass), np.asarray(moment, dtype=float)


def _scale(v, k):
    return (v[0] * k, v[1] * k, v[2] * k)


def _support(ops: Ops, load: Load, frame: str, rot):
    """The static support wrench of one frame's bodies about the frame's centre: F (N, a
    constant) and M (N mm, base axes) = (R sum m c) x F / m."""
    mass, first = load.lumped(frame)
    force = tuple(float(-_NEWTON * mass * g) for g in load.gravity)
    if mass == 0.0:
        return force, (0.0, 0.0, 0.0)
    arm = _matvec(rot, tuple(float(c / mass) for c in first))
    return force, _cross(arm, force)


def _block_products(cols: list, rows: range) -> dict:
    """The cross products over three rows of every pair of H's columns: ``{(j, k): (x, y, z)}``
    for j < k, each component a 2x2 minor (``col_j x col_k`` restricted to ``rows``)."""
    r0, r1, r2 = rows
    out = {}
    for j in range(6):
        for k in range(j + 1, 6):
            a, b = cols[j], cols[k]
            out[(j, k)] = (
                a[r1] * b[r2] - a[r2] * b[r1],
                a[r2] * b[r0] - a[r0] * b[r2],
                a[r0] * b[r1] - a[r1] * b[r0],
            )
    return out


def _hexapod_cramer(cols: list, rhs: tuple, det) -> list:
    """``f`` of ``H f = rhs`` by Cramer's rule, H given by its six columns (tuples of six
    entries), with the generalised Laplace expansion along rows 0-2 of the model's
    determinant: every 3x3 minor of the top and bottom blocks over a triple of columns is
    ``col_a . (col_b x col_c)``, and replacing column i by ``rhs`` changes only the minors
    whose triple holds i, each then ``rhs . (cross of the other two)``. The minors and cross
    products are shared by the six numerators (about a third of the operations of six
    separate determinants); ``det`` is det H (the model's, computed once per pose), the
    division comes last."""
    ix = _LAPLACE
    blocks = []
    for rows in (range(0, 3), range(3, 6)):
        cross = _block_products(cols, rows)
        r = list(rows)
        minors = [
            _dot(tuple(cols[a][q] for q in r), cross[(b, c)])
            for a, b, c in zip(ix["ta"], ix["tb"], ix["tc"], strict=True)
        ]
        w = tuple(rhs[q] for q in r)
        blocks.append((cross, minors, w))
    triples = list(zip(ix["ta"], ix["tb"], ix["tc"], strict=True))

    def replaced(block, t: int, i: int):
        cross, minors, w = block
        a, b, c = triples[t]
        if i == a:
            return _dot(w, cross[(b, c)])
        if i == b:  # col_a . (w x col_c) = w . (col_c x col_a) = -w . (col_a x col_c)
            return -_dot(w, cross[(a, c)])
        if i == c:
            return _dot(w, cross[(a, b)])
        return minors[t]

    top, bottom = blocks

    def expansion(i: int):
        total = 0.0
        for t, (rest, sign) in enumerate(zip(ix["rest"], ix["sign"], strict=True)):
            term = replaced(top, t, i) * replaced(bottom, rest, i)
            total = total + term if sign > 0 else total - term
        return total

    return [expansion(i) / det for i in range(6)]


@functools.cache
def _stacked_indices() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Gather indices of :func:`_hexapod_cramer_stacked`: for each of the 20 Laplace terms
    (t-major) and each of the six numerators, the top factor's and the
    bottom factor's index into ``[20 minors, 20 x 3 replaced minors]``, and the terms'
    signs."""
    ix = _LAPLACE
    triples = list(zip(ix["ta"], ix["tb"], ix["tc"], strict=True))
    top = np.zeros((20, 6), dtype=int)
    bottom = np.zeros((20, 6), dtype=int)
    for t, rest in enumerate(ix["rest"]):
        for i in range(6):
            top[t, i] = 20 + 20 * triples[t].index(i) + t if i in triples[t] else t
            bottom[t, i] = 20 + 20 * triples[rest].index(i) + rest if i in triples[rest] else rest
    return top.ravel(), bottom.ravel(), np.asarray(ix["sign"])


def _hexapod_cramer_stacked(rows: list, rhs: tuple, det) -> list:
    """:func:`_hexapod_cramer` for the interval back-ends, whose cost is per operation: the
    rows of H are arrays over its six columns, and every step is one operation on stacked
    arrays (the 15 cross products of a block, its 20 minors, the 60 replaced minors, the
    120 products of the six numerators; ``det`` is det H)."""
    top_ix, bottom_ix, signs = _stacked_indices()
    ix = _LAPLACE
    pa, pb = ix["pair_a"], ix["pair_b"]
    blocks = []
    for r in (0, 3):
        r0, r1, r2 = rows[r], rows[r + 1], rows[r + 2]
        a0, a1, a2 = r0[pa], r1[pa], r2[pa]
        b0, b1, b2 = r0[pb], r1[pb], r2[pb]
        c0, c1, c2 = a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0
        bc = ix["bc"]
        minors = r0[ix["ta"]] * c0[bc] + r1[ix["ta"]] * c1[bc] + r2[ix["ta"]] * c2[bc]
        w = rhs[r : r + 3]
        wc = c0 * w[0] + c1 * w[1] + c2 * w[2]  # w . (col_j x col_k) for the 15 pairs
        blocks.append(concatenate([minors, wc[ix["bc"]], -wc[ix["ac"]], wc[ix["ab"]]]))
    prod = blocks[0][top_ix] * blocks[1][bottom_ix]  # (20 x 6, M), t-major
    total = prod[0:6] if signs[0] > 0 else -prod[0:6]
    for t in range(1, 20):
        part = prod[6 * t : 6 * t + 6]
        total = total + part if signs[t] > 0 else total - part
    return [total[i] / det for i in range(6)]


def _cramer_columns(cols: list, rhs: tuple, det, solve6: bool) -> list:
    """``x`` of ``M x = rhs`` by Cramer's rule, M given by its columns (each a tuple of
    entries), ``det`` its determinant (division last: one division per unknown)."""
    out = []
    n = len(cols)
    for i in range(n):
        replaced = [rhs if j == i else cols[j] for j in range(n)]
        if solve6:
            rows = [[replaced[c][r] for c in range(n)] for r in range(n)]
            num = det6_laplace(rows)
        else:
            num = det3_columns(replaced)
        out.append(num / det)
    return out


def support_wrenches(
    ops: Ops, geo: Geometry, kin: Kinematics, pose: tuple, load: Load, frame_wrenches=None
):
    """What the legs must carry at a pose under ``load``: held still, or with the frames'
    own support wrenches given (``frame_wrenches``, a moving load).

    ``frame_wrenches`` maps ``"A"`` and ``"E"`` to ``(F, M)``: the force (N) and the moment
    about the frame's centre (N mm, base axes) the frame's bodies need (their weight and
    inertia); None: the static ones. The external wrench is taken from ``load`` either way.

    Returns
    -------
    w_a : tuple of 6 scalars
        ``W_A`` about A's centre: force (N) then moment (N mm), base axes; the right-hand
        side of ``H f_hex = W_A``.
    w_tri : tuple of 3 scalars
        ``J_E^T W_E`` (N, N mm, N mm): the right-hand side of ``J_T^T f_tri = J_E^T W_E``.
    """
    sp = kin.split
    r_e = rot_xyz(ops, pose[3], pose[4], pose[5])
    # W_E about E's centre: E's bodies, less the external wrench moved from the tool point
    if frame_wrenches is None:
        f_e, m_e = _support(ops, load, "E", r_e)
        f_a, m_a = _support(ops, load, "A", sp.r_a)
    else:
        (f_e, m_e), (f_a, m_a) = frame_wrenches["E"], frame_wrenches["A"]
    w = [float(x) for x in load.wrench]
    if any(w):
        f_ext, m_ext = tuple(w[:3]), tuple(w[3:])
        lever = _matvec(r_e, tuple(float(t) for t in geo.tool_offset))
        m_ext = _add(m_ext, _cross(lever, f_ext))
        f_e = tuple(a - b for a, b in zip(f_e, f_ext, strict=True))
        m_e = tuple(a - b for a, b in zip(m_e, m_ext, strict=True))
    # W_A about A's centre: A's bodies plus W_E moved from E's centre
    e_from_a = _matvec(sp.r_a, (0.0, 0.0, sp.q_tri[0] + geo.h_tri))
    f_total = tuple(a + b for a, b in zip(f_a, f_e, strict=True))
    m_total = _add(_add(m_a, m_e), _cross(e_from_a, f_e))
    r_a = sp.r_a
    axis_z = (r_a[0][2], r_a[1][2], r_a[2][2])
    axis_x = (r_a[0][0], r_a[1][0], r_a[2][0])
    axis_y = _matvec(r_a, _matvec(rot_x(ops, sp.q_tri[1]), (0.0, 1.0, 0.0)))
    w_tri = (_dot(f_e, axis_z), _dot(m_e, axis_x), _dot(m_e, axis_y))
    return (*f_total, *m_total), w_tri


def _columns(kin: Kinematics) -> tuple[list, list]:
    """H's six columns and J_T^T's three columns (J_T's rows), each a tuple of entries."""
    rows, tc = kin.hex_rows, kin.tri_columns
    cols6 = [tuple(rows[r][i] for r in range(6)) for i in range(6)]
    cols3 = [(tc[0][j], tc[1][j], tc[2][j]) for j in range(3)]
    return cols6, cols3


def static_leg_forces(
    ops: Ops, geo: Geometry, kin: Kinematics, pose: tuple, load: Load, frame_wrenches=None
):
    """The nine static leg forces (N, compression positive) of a pose under ``load`` (with
    ``frame_wrenches``, see :func:`support_wrenches`: the forces of a moving load).

    Parameters
    ----------
    ops : Ops
        The back-end (numpy, CasADi, intervals, interval duals).
    geo : Geometry
    kin : Kinematics
        :func:`~hybrid_opt.kinematics._model.inverse_kinematics` of ``pose`` (its H, J_T and
        split).
    pose : tuple of 6 scalars
        x, y, z (mm), alpha, beta, gamma (rad).
    load : Load

    Returns
    -------
    list of 9 scalars
        f_1 .. f_9, N (legs 1-6 hexapod, 7-9 tripod).
    """
    w_a, w_tri = support_wrenches(ops, geo, kin, pose, load, frame_wrenches)
    cols6, cols3 = _columns(kin)
    if ops.stacked:
        hexf = _hexapod_cramer_stacked(kin.hex_rows, w_a, kin.det_hex())
    else:
        hexf = _hexapod_cramer(cols6, w_a, kin.det_hex())
    trif = _cramer_columns(cols3, w_tri, kin.det_tri(), solve6=False)
    return [*hexf, *trif]


def statics_residual(ops: Ops, geo: Geometry, kin: Kinematics, pose: tuple, load: Load, f):
    """``H f_hex - W_A`` (6) and ``J_T^T f_tri - J_E^T W_E`` (3) for given leg forces ``f``
    (9 scalars, N): zero exactly for the static forces. The optimal planner lifts the forces
    into variables tied by these equalities (cheaper than Cramer's rule in its derivatives)."""
    w_a, w_tri = support_wrenches(ops, geo, kin, pose, load)
    cols6, cols3 = _columns(kin)
    out = []
    for r in range(6):
        total = -w_a[r]
        for i in range(6):
            total = total + cols6[i][r] * f[i]
        out.append(total)
    for k in range(3):
        total = -w_tri[k]
        for j in range(3):
            total = total + cols3[j][k] * f[6 + j]
        out.append(total)
    return out
