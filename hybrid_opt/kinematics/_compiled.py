"""Legs and both ratios of batches of poses through a compiled C kernel.

The kernel is the model's CasADi form (:func:`~hybrid_opt.kinematics._symbolic.
kinematics_expressions`: the same definition as the numpy one) with common subexpressions
merged, written as C over four poses per step (the batch form of
:func:`~hybrid_opt._runtime.kernel_cache.batched`) and compiled once per robot geometry,
compiler and flags into the kernel cache folder, where it is kept, checked and shared as
every library of that cache is. A batch of :data:`COMPILED_MIN` poses or more waits for its
compile; a smaller one (a sampled check) uses the kernel when the cache has it and numpy
otherwise, the kernel then compiled in the background for the next run. Without a compiler,
with ``HYBRID_OPT_COMPILE=0`` or with a cache folder that cannot be written, numpy evaluates
(:meth:`~hybrid_opt.kinematics.Robot.evaluate`).

The two paths agree to rounding: legs to 1e-15 relative, the ratios to about 1e-15 of their
home value 1 (CasADi writes ``x * (1 / l)`` as ``x / l``, one rounding fewer).
"""

from __future__ import annotations

import hashlib
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hybrid_opt.kinematics._numeric import as_deltas, as_poses

if TYPE_CHECKING:
    import casadi as ca

    from hybrid_opt._runtime.batch_kernel import BatchKernel
    from hybrid_opt.kinematics._robot import Robot

__all__ = [
    "COMPILED_MIN",
    "Kernel",
    "kernel_digest",
    "kernel_for",
    "kernel_function",
    "legs_and_ratios",
    "trig_function",
]

#: batches of at least this many poses wait for the kernel's compile when the cache lacks it
#: (smaller ones use it only when it is at hand: numpy's cost there is mostly per call)
COMPILED_MIN = 20_000


@dataclass(frozen=True)
class Kernel:
    """A loaded kernel: legs (N, 9) mm and both ratios (N,) of poses (N, 6) mm, rad and
    split factors (N, 3).

    Attributes
    ----------
    library : Path
        The shared library in the cache folder.
    compile_s : float
        Time this process spent building it, s (0.0: taken from the cache).
    """

    library: Path
    compile_s: float
    _batch: BatchKernel

    def __call__(self, poses: np.ndarray, deltas: np.ndarray) -> dict[str, np.ndarray]:
        """Legs and both ratios of checked float poses (N, 6) and deltas (N, 3)."""
        legs, rh, rt = self._batch(poses, deltas)
        return {"legs": legs, "det_hex_ratio": rh[:, 0], "det_tri_ratio": rt[:, 0]}


#: the kernel function of each robot geometry, by fingerprint and form (built once per
#: process)
_FUNCTIONS: dict[tuple[str, bool], ca.Function] = {}
#: kernels of this process by cache folder and fingerprint (None: none at hand there without
#: a compile; asked again with one, for a large batch)
_KERNELS: dict[tuple[str, str], Kernel | None] = {}


def kernel_function(robot: Robot, given_trig: bool = False) -> ca.Function:
    """``robot``'s kernel as a CasADi function ``kinematics(pose[6], delta[3]) -> (legs[9],
    det_hex_ratio, det_tri_ratio)``, common subexpressions merged (the geometry and home
    determinants are constants in it). ``given_trig``: ``kinematics_trig(pose[6], delta[3],
    trig[6])``, the cosines and sines of the pose's angles an input (:func:`trig_function`'s
    output; the same operations otherwise, so the same numbers)."""
    mark = (kernel_digest(robot), given_trig)
    if mark not in _FUNCTIONS:
        import casadi as ca

        from hybrid_opt.kinematics._symbolic import kinematics_expressions

        pose, delta, trig = ca.SX.sym("pose", 6), ca.SX.sym("delta", 3), ca.SX.sym("trig", 6)
        legs, det_hex, det_tri = kinematics_expressions(
            robot.geometry, pose, delta, trig if given_trig else None
        )
        outs = ca.cse([legs, det_hex / robot.det_hex_home, det_tri / robot.det_tri_home])
        args = [pose, delta, trig] if given_trig else [pose, delta]
        name = "kinematics_trig" if given_trig else "kinematics"
        _FUNCTIONS[mark] = ca.Function(name, args, outs)
    return _FUNCTIONS[mark]


def trig_function() -> ca.Function:
    """``pose_trig(pose[6]) -> (cos alpha, sin alpha, cos beta, sin beta, cos gamma, sin
    gamma)``: the input :func:`kernel_function`'s ``given_trig`` form takes."""
    import casadi as ca

    from hybrid_opt.kinematics._symbolic import pose_trig_expressions

    pose = ca.SX.sym("pose", 6)
    return ca.Function("pose_trig", [pose], [pose_trig_expressions(pose)])


def kernel_digest(robot: Robot) -> str:
    """A digest of what a kernel depends on in ``robot``: its geometry and home determinants."""
    geo = robot.geometry
    h = hashlib.sha256()
    for name in ("base_joints", "platform_joints", "lower_joints", "upper_joints", "tool_offset"):
        h.update(np.ascontiguousarray(getattr(geo, name), dtype=float).tobytes())
    h.update(np.array([geo.h_hex, geo.h_tri, robot.det_hex_home, robot.det_tri_home]).tobytes())
    return h.hexdigest()


def kernel_for(robot: Robot, build: bool = True) -> Kernel | None:
    """``robot``'s compiled kernel: loaded from the cache folder, else compiled now (when
    ``build``) or in the background (without: None meanwhile); None when there is none to be
    had (no compiler, ``HYBRID_OPT_COMPILE=0``, a failed compile or a folder that cannot be
    written: one notice in the log, numpy is used)."""
    from hybrid_opt._runtime import kernel_cache  # CasADi: not for a process that never needs it

    mark = kernel_digest(robot)
    place = (str(kernel_cache.cache_dir()), mark)
    if place in _KERNELS:  # a large batch does not settle for none, nor for the quick one
        cached = _KERNELS[place]
        if not build or (cached is not None and not cached._batch.quick):
            return cached
    fn = kernel_function(robot)
    before = kernel_cache.stats.compiled
    t0 = time.perf_counter()
    batch = kernel_cache.batched(fn, now=build)
    compiled_here = kernel_cache.stats.compiled > before
    kernel = (
        None
        if batch is None
        else Kernel(batch.library, time.perf_counter() - t0 if compiled_here else 0.0, batch)
    )
    _KERNELS[place] = kernel
    return kernel


def legs_and_ratios(
    robot: Robot, poses, delta=0.5, *, any_delta: bool = False, compiled: bool | None = None
) -> dict[str, np.ndarray]:
    """Legs and both ratios, as :meth:`Robot.evaluate <hybrid_opt.kinematics.Robot.evaluate>`,
    by the compiled kernel where it is at hand and numpy otherwise.

    Parameters
    ----------
    robot : Robot
    poses : array_like, shape (N, 6)
        End-effector poses relative to home, mm and rad.
    delta : float or array_like, shape (N,), (N, 3) or (1, 3)
        In [0, 1] (unless ``any_delta``).
    any_delta : bool
        Evaluate a split factor outside [0, 1] too.
    compiled : bool or None
        None: the kernel, compiled now for N >= :data:`COMPILED_MIN` when the cache lacks
        it, for fewer poses only when the cache has it (else compiled in the background)
        and CasADi is loaded already (a planning process: the lookup imports CasADi and
        builds the kernel's function, 0.2 s, more than ``check``'s few small batches cost in
        numpy); True: the kernel whatever N, compiled now if need be; False: numpy. Each
        falls back to numpy where no kernel can be had.

    Returns
    -------
    dict
        ``legs`` (N, 9) mm, ``det_hex_ratio`` (N,), ``det_tri_ratio`` (N,).

    Raises
    ------
    InputError
        Poses or delta not real, finite and of a known shape; delta outside [0, 1].
    """
    p = as_poses(poses)
    n = p.shape[0]
    build = compiled is True or n >= COMPILED_MIN
    kernel = None
    if compiled is not False and (build or "casadi" in sys.modules):
        kernel = kernel_for(robot, build=build)
    if kernel is None:
        return robot.evaluate(p, delta, any_delta=any_delta)
    return kernel(p, as_deltas(delta, n, bounded=not any_delta))
