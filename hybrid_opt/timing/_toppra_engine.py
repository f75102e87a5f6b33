"""toppra's own TOPP-RA as the timing stage's engine (``timing.engine: toppra``).

The native engine (:func:`hybrid_opt.timing._topp.topp_ra`, numpy) is toppra's algorithm
with the interpolation discretisation; this module runs toppra 0.6.10 itself on the same
grid and the same limits, and returns the same :class:`~hybrid_opt.timing._topp.ToppResult`
(ds/dt at the grid points), so that the time law, its verification and correction, and the
slowing for the force limits that follow are shared unchanged.

The path toppra sees (:func:`legs_path`) is the nine legs ``l(s)``, s = u in [0, 1], with a
tenth coordinate s itself, whose speed limit ``s_cap`` caps ds/dt (near the ends of a
septic path the legs hardly move with s and nothing else bounds it). The constraints
(:func:`toppra_constraints`), every one with toppra's **interpolation** discretisation (the
native engine's: a limit of stage i holds at ``s_i`` and, through ``x_{i+1} = x_i + 2 ds
u_i``, at ``s_{i+1}``):

- ``JointVelocityConstraint``: ``|l'_j| ds/dt <= v_max_j`` (mm/s) and ``ds/dt <= s_cap``;
- ``JointAccelerationConstraint``: ``|l'_j d2s/dt2 + l''_j (ds/dt)^2| <= a_max_j`` (mm/s^2),
  none on s;
- with force limits, ``SecondOrderConstraint`` with ``w = inv_dyn(q, qd, qdd)`` the nine leg
  forces (N) and ``F = [I; -I]``, ``g = [F_max; F_max]`` (``|w_k| <= F_max_k``). The
  inverse dynamics is the moving load's along the path: a state on the path is ``q =
  (l(s), s)``, ``qd = (l' sd, sd)``, ``qdd = (l' sdd + l'' sd^2, sdd)``, so its tenth
  coordinates give s, ds/dt and d2s/dt2 exactly, and the forces are ``A(s) sdd + B(s) sd^2
  + C(s)`` (exact: affine in sdd and sd^2) with the rows A, B, C of the timing stage
  (:func:`~hybrid_opt.timing._time_optimal._force_rows`) at the grid point s. toppra
  evaluates it at the grid points only (at ``(qd, qdd) = (0, 0)``, ``(0, q')`` and ``(q',
  q'')``, from which it recovers A, B and C); a call at any other s is an error.

toppra (which imports matplotlib.pyplot and scipy.interpolate) is imported only when this
engine is chosen (:func:`topp_engine`); without it, :class:`~hybrid_opt.errors.InputError`
names ``timing.engine`` and the extra to install. Its failures become the native codes:
``FailUncontrollable`` is :attr:`ToppCode.UNCONTROLLABLE` (at the stage whose set came out
empty), any other code or a NaN in its ds/dt :attr:`ToppCode.FORWARD_FAILED`. toppra lowers
each forward step by 0.01 % of x (its safety factor): its law is a little slower than the
native one, by about that much.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from typing import TYPE_CHECKING

import numpy as np

from hybrid_opt.errors import InputError
from hybrid_opt.timing._topp import ToppCode, ToppResult, refused_inputs

if TYPE_CHECKING:
    from hybrid_opt.problem import Problem

__all__ = ["legs_path", "topp_engine", "toppra_constraints", "toppra_instance", "toppra_topp"]

#: ``legs_of(s) -> (l, dl/ds, d2l/ds2)``, each (M, 9) in mm, at path parameters s (M,)
LegsOf = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]


def _import_toppra():
    """toppra's algorithm and constraint modules, or InputError naming the field and extra."""
    try:
        import toppra.algorithm as algo
        import toppra.constraint as constraint
    except ImportError as exc:
        raise InputError(
            "timing.engine: toppra is not installed: install the extra (pip install "
            f"'hybrid_opt[toppra]') or use engine: native ({exc})"
        ) from None
    return algo, constraint


def legs_path(legs_of: LegsOf):
    """The legs ``l(s)`` and s itself as toppra's geometric path (an
    ``AbstractGeometricPath``, 10 coordinates, s in [0, 1]; imports toppra).

    Parameters
    ----------
    legs_of : callable
        ``legs_of(s) -> (l, dl/ds, d2l/ds2)``, each (M, 9) mm, at s of shape (M,).
    """
    from toppra.interpolator import AbstractGeometricPath

    class _Legs(AbstractGeometricPath):
        def __call__(self, path_positions, order: int = 0) -> np.ndarray:
            s = np.atleast_1d(np.asarray(path_positions, dtype=float))
            if order not in (0, 1, 2):
                raise ValueError(f"order {order} is not supported (0, 1 or 2)")
            legs = legs_of(np.clip(s, 0.0, 1.0))[order]
            own = s if order == 0 else np.full_like(s, 1.0 if order == 1 else 0.0)
            out = np.column_stack([legs, own])
            return out[0] if np.ndim(path_positions) == 0 else out

        @property
        def dof(self) -> int:
            return 10

        @property
        def path_interval(self) -> np.ndarray:
            return np.array([0.0, 1.0])

    return _Legs()


def _inverse_dynamics(grid: np.ndarray, extra: tuple) -> Callable:
    """The leg forces (9,), N, of the state ``(q, qd, qdd)`` of the 10-coordinate path at a
    grid point: ``A sdd + B sd^2 + C`` there, s, sd, sdd its tenth coordinates."""
    a, b, c = (np.asarray(e, dtype=float) for e in extra[:3])

    def inv_dyn(q, qd, qdd):
        s = float(q[9])
        i = int(np.searchsorted(grid, s))
        if i >= len(grid) or grid[i] != s:
            raise ValueError(f"the force rows are known at the grid points only, not s = {s!r}")
        return a[i] * qdd[9] + b[i] * qd[9] ** 2 + c[i]

    return inv_dyn


def toppra_constraints(v_max, a_max, s_cap: float, grid=None, extra=None) -> list:
    """toppra's constraints of the 10-coordinate path (see the module), all with the
    interpolation discretisation.

    Parameters
    ----------
    v_max, a_max : array_like, shape (9,)
        mm/s and mm/s^2.
    s_cap : float
        The cap on ds/dt, 1/s.
    grid : np.ndarray, shape (N + 1,), optional
        The grid, with ``extra``.
    extra : tuple (A, B, C, F), optional
        The force rows at the grid points (A, B, C of shape (N + 1, 9), N s^2, N s^2, N) and
        their caps F (9,), N: a ``SecondOrderConstraint``.
    """
    _, constraint = _import_toppra()
    interp = constraint.DiscretizationType.Interpolation
    v = np.append(np.asarray(v_max, dtype=float), s_cap)
    a = np.append(np.asarray(a_max, dtype=float), np.inf)
    cons = [
        constraint.JointVelocityConstraint(np.column_stack([-v, v])),
        constraint.JointAccelerationConstraint(
            np.column_stack([-a, a]), discretization_scheme=interp
        ),
    ]
    if extra is not None:
        caps = np.asarray(extra[3], dtype=float)
        rows = len(caps)
        f = np.vstack([np.eye(rows), -np.eye(rows)])
        g = np.concatenate([caps, caps])
        cons.append(
            constraint.SecondOrderConstraint(
                _inverse_dynamics(np.asarray(grid, dtype=float), extra),
                lambda _q: f,
                lambda _q: g,
                dof=10,
                discretization_scheme=interp,
            )
        )
    return cons


def toppra_instance(
    legs_of: LegsOf, grid, v_max, a_max, s_cap: float, extra=None, parametrizer=None
):
    """toppra's ``TOPPRA`` (seidel solver) of the 10-coordinate path on ``grid`` under
    :func:`toppra_constraints`; ``parametrizer`` as toppra takes it (its trajectory's)."""
    algo, _ = _import_toppra()
    grid = np.asarray(grid, dtype=float)
    return algo.TOPPRA(
        toppra_constraints(v_max, a_max, s_cap, grid, extra),
        legs_path(legs_of),
        gridpoints=grid,
        solver_wrapper="seidel",
        parametrizer=parametrizer,
    )


def _refused(grid, dl, ddl, v_max, a_max, s_cap, extra) -> ToppResult | None:
    """The inputs that :func:`~hybrid_opt.timing._topp.topp_ra` refuses, with its codes."""
    bad = refused_inputs(dl, ddl, v_max, a_max, s_cap, extra)
    if bad is not None:
        return bad
    still = np.max(np.abs(dl) / np.asarray(v_max, dtype=float), axis=1) == 0
    if not np.isfinite(s_cap) and still.any():
        return ToppResult(ToppCode.UNBOUNDED, stage=int(np.argmax(still)))
    return None


def toppra_topp(
    legs_of: LegsOf, grid, dl, ddl, v_max, a_max, s_cap: float = np.inf, extra=None
) -> ToppResult:
    """The time-optimal rest-to-rest ds/dt on ``grid`` by toppra's ``TOPPRA``: the
    arguments and the result of :func:`~hybrid_opt.timing._topp.topp_ra`, and the path.

    Parameters
    ----------
    legs_of : callable
        ``legs_of(s) -> (l, dl/ds, d2l/ds2)`` (each (M, 9), mm) of the path, whose values at
        the grid points are ``dl`` and ``ddl``.
    grid, dl, ddl, v_max, a_max, s_cap, extra
        As :func:`~hybrid_opt.timing._topp.topp_ra` (s; mm; mm/s, mm/s^2; 1/s; N).

    Returns
    -------
    ToppResult
        ds/dt at the grid points (1/s) and toppra's controllable sets of (ds/dt)^2 (1/s^2),
        or the code and stage of the failure.
    """
    grid = np.asarray(grid, dtype=float)
    dl, ddl = np.asarray(dl, dtype=float), np.asarray(ddl, dtype=float)
    if extra is not None:
        extra = tuple(np.asarray(e, dtype=float) for e in extra)
    refused = _refused(grid, dl, ddl, v_max, a_max, s_cap, extra)
    if refused is not None:
        return refused
    algo, _ = _import_toppra()
    inst = toppra_instance(legs_of, grid, v_max, a_max, s_cap, extra)
    _, sd, _, k = inst.compute_parameterization(0.0, 0.0, return_data=True)
    code = inst.problem_data.return_code
    k = None if k is None else np.asarray(k, dtype=float)
    ok = algo.ParameterizationReturnCode.Ok
    if code is ok and sd is not None and np.all(np.isfinite(sd)):
        return ToppResult(ToppCode.OK, sd=np.asarray(sd, dtype=float), controllable=k)
    if code is algo.ParameterizationReturnCode.FailUncontrollable:
        empty = np.flatnonzero(np.isnan(k).any(axis=1)) if k is not None else []
        stage = int(empty.max()) if len(empty) else 0
        return ToppResult(ToppCode.UNCONTROLLABLE, stage=stage, controllable=k)
    # any other code (the forward pass lost: ds/dt NaN from the stage after the failed one)
    lost = np.flatnonzero(~np.isfinite(sd)) if sd is not None else np.zeros(1, dtype=int)
    stage = max(int(lost[0]) - 1, 0) if len(lost) else 0
    return ToppResult(ToppCode.FORWARD_FAILED, stage=stage, controllable=k)


def topp_engine(problem: Problem, legs_of: LegsOf) -> Callable[..., ToppResult]:
    """The TOPP-RA of ``problem.timing.engine``, called as
    :func:`~hybrid_opt.timing._topp.topp_ra` is: ``topp_ra`` itself (``native``) or
    :func:`toppra_topp` on the path ``legs_of`` (``toppra``, imported here: not timed with
    the computation).

    Raises
    ------
    InputError
        ``toppra`` was chosen and is not installed.
    """
    engine = problem.timing.engine
    if engine == "native":
        from hybrid_opt.timing import _topp  # looked up per call, so a patched topp_ra applies

        return _topp.topp_ra
    if engine != "toppra":
        raise InputError(f"timing.engine: must be 'native' or 'toppra', got {engine!r}")
    _import_toppra()
    return partial(toppra_topp, legs_of)
