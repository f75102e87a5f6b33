"""The actuator forces along a timed motion: each leg's force (N, compression positive) under
the problem's moving load, recomputed from the profile itself, and the uniform slowing that
keeps them within ``(1 - margins.force) f_max``.

Along a motion ``q(u(t))`` every body's acceleration is linear in ``(u'', u'^2)``, so each
force is ``f = A(u) u'' + B(u) u'^2 + C(u)`` with ``C`` the static force. The forces are
evaluated at the profile's rows, ``u'`` and ``u''`` recovered from the rows' leg speeds and
accelerations (exact: ``v = l' u'``, ``a = l' u'' + l'' u'^2``), and at extra points of the
time law where its acceleration jumps. Stretching the time law by k scales ``A u'' + B u'^2``
by ``1 / k^2``: the smallest k that brings every checked force within its cap is exact at the
checked points. The legs are massless and the joints frictionless.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from hybrid_opt.paths import PlannedPath
    from hybrid_opt.problem import Problem

__all__ = [
    "ForceCheck",
    "checked_forces",
    "dynamic_forces",
    "force_check",
    "row_rates",
    "static_forces",
]


#: each problem's CasADi function of the dynamic forces, built once, forgotten with it
_FUNCTIONS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _function(problem: Problem):
    fn = _FUNCTIONS.get(problem)
    if fn is None:
        from hybrid_opt._runtime.kernel_cache import compiled
        from hybrid_opt.kinematics import dynamic_forces_function

        sx = dynamic_forces_function(problem.robot.geometry, problem.load)
        # compiled to C through the kernel cache (about 0.4 s once per robot and load, then
        # 5x the virtual machine); the SX function where nothing compiles
        fn = _FUNCTIONS[problem] = compiled(sx) or sx
    return fn


def dynamic_forces(problem: Problem, path: PlannedPath, u, sd, sdd) -> np.ndarray:
    """Leg forces (M, 9), N, at path parameters ``u`` moving with ``u' = sd`` (1/s) and ``u''
    = sdd`` (1/s^2)."""
    u = np.asarray(u, dtype=float)
    q, dq, ddq = path.derivatives(u)
    sd = np.asarray(sd, dtype=float)[:, None]
    sdd = np.asarray(sdd, dtype=float)[:, None]
    qd = dq * sd
    qdd = ddq * sd**2 + dq * sdd
    from hybrid_opt._runtime.kernel_cache import mapped

    fn = mapped(_function(problem), len(u))
    with np.errstate(all="ignore"):
        out = np.array(fn(q.T, qd.T, qdd.T)).T
    return np.where(np.isnan(out), np.inf, out)


@dataclass(frozen=True)
class ForceCheck:
    """The forces at the checked points of a motion.

    Attributes
    ----------
    forces : np.ndarray, shape (M, 9)
        N, at the checked points (the profile's rows first).
    static : np.ndarray, shape (M, 9)
        The static forces at the same points (``C``), N.
    ratio : float
        Largest ``|f| / f_max``.
    stretch : float
        The uniform slowing (>= 1) of the time law that brings every checked force within
        its cap; 1.0 when none is needed, inf when a static force is already over it.
    worst : tuple of (int, float)
        Leg (1..9) and the path parameter u of the largest ``|f| / cap``.
    """

    forces: np.ndarray
    static: np.ndarray
    ratio: float
    stretch: float
    worst: tuple


def force_check(problem: Problem, path: PlannedPath, u, sd, sdd) -> ForceCheck:
    """Forces at ``(u, u', u'')`` and the stretch of the time law they need (see the module)."""
    f = dynamic_forces(problem, path, u, sd, sdd)
    return checked_forces(problem, u, f, static_forces(problem, path, u))


def static_forces(problem: Problem, path: PlannedPath, u) -> np.ndarray:
    """The static leg forces (M, 9), N, at path parameters ``u`` (numpy; inf where the
    solve has no value)."""
    poses, deltas = path.curve(np.asarray(u, dtype=float))
    with np.errstate(all="ignore"):
        c = problem.robot.leg_forces(poses, deltas, problem.load)
    return np.where(np.isnan(c), np.inf, c)


def checked_forces(problem: Problem, u, f: np.ndarray, c: np.ndarray) -> ForceCheck:
    """The :class:`ForceCheck` of forces ``f`` (M, 9), N, whose static parts are ``c``, at
    path parameters ``u`` (M,)."""
    caps = problem.force_limits
    f_max = problem.robot.f_max
    d = f - c
    with np.errstate(all="ignore"):
        room_up = np.where(d > 0, d / (caps - c), 0.0)
        room_dn = np.where(d < 0, -d / (caps + c), 0.0)
        need = np.maximum(room_up, room_dn)
    static_over = np.any(np.abs(c) > caps)
    k2 = (
        float(np.max(np.where(np.isfinite(need) & (need >= 0), need, np.inf))) if need.size else 0.0
    )
    stretch = np.inf if static_over else max(1.0, float(np.sqrt(k2)))
    scaled = np.abs(f) / caps
    i, j = np.unravel_index(int(np.argmax(scaled)), scaled.shape)
    ratio = float(np.max(np.abs(f) / f_max)) if f.size else 0.0
    return ForceCheck(f, c, ratio, stretch, (int(j) + 1, float(np.asarray(u)[i])))


def row_rates(problem: Problem, path: PlannedPath, profile) -> tuple[np.ndarray, np.ndarray]:
    """``u'`` (1/s) and ``u''`` (1/s^2) at a profile's rows, from its leg speeds and
    accelerations and the path's leg derivatives: least squares over the nine legs of ``v =
    l' u'`` and ``a - l'' u'^2 = l' u''`` (exact up to rounding; 0 where no leg moves)."""
    q, dq, ddq = path.derivatives(profile.u)
    _, dl, ddl = problem.robot.leg_derivatives(q, dq, ddq)
    den = np.sum(dl * dl, axis=1)
    moving = den > 1e-18
    safe = np.where(moving, den, 1.0)
    sd = np.where(moving, np.sum(dl * profile.speeds, axis=1) / safe, 0.0)
    rest = profile.accels - ddl * sd[:, None] ** 2
    sdd = np.where(moving, np.sum(dl * rest, axis=1) / safe, 0.0)
    return sd, sdd
