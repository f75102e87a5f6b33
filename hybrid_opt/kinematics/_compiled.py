"""Legs and both ratios of large batches of poses through a compiled C kernel.

The kernel is the model's CasADi form (:func:`~hybrid_opt.kinematics._symbolic.
kinematics_expressions`: the same definition as the numpy one) with common subexpressions
merged, written as C over four poses per step (:mod:`~hybrid_opt.kinematics._emit_c`) and
compiled with the C compiler once per robot geometry, compiler and flags into the kernel
cache folder (:func:`~hybrid_opt._runtime.kernel_cache.cache_dir`). A library is compiled
under a temporary name and renamed into place, and loaded only when its SHA-256 digest is
the one recorded beside it. Without a compiler, with ``HYBRID_OPT_COMPILE=0``, with a cache
folder that cannot be written, or for batches below :data:`COMPILED_MIN` poses, numpy
evaluates (:meth:`~hybrid_opt.kinematics.Robot.evaluate`).

The two paths agree to rounding: legs to 1e-15 relative, the ratios to about 1e-15 of their
home value 1 (CasADi writes ``x * (1 / l)`` as ``x / l``, one rounding fewer).
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import logging
import platform
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

# the kernel cache's own compiler lookup, compiler identity and digest (one definition)
from hybrid_opt._runtime.kernel_cache import _compiler, _compiler_id, _digest
from hybrid_opt.kinematics._numeric import as_deltas, as_poses

if TYPE_CHECKING:
    from hybrid_opt.kinematics._robot import Robot

__all__ = ["COMPILED_MIN", "Kernel", "kernel_for", "legs_and_ratios"]

_LOG = logging.getLogger(__name__)

#: batches of at least this many poses use the compiled kernel (smaller ones: numpy, whose
#: cost there is mostly per call, not per pose)
COMPILED_MIN = 20_000
#: the C entry point's name
_ENTRY = "kinematics_batch"
#: a compile taking longer than this (s) is abandoned (numpy is used)
_COMPILE_TIMEOUT_S = 120


@functools.lru_cache(maxsize=1)
def _flags() -> tuple[str, ...]:
    """``-O2`` without fused multiply-add (IEEE results as numpy's); AVX2 where the processor
    has it (the flags are part of a library's key, so a cache shared with a machine without
    AVX2 never hands it this library)."""
    flags = ["-O2", "-ffp-contract=off", "-shared", "-fPIC"]
    try:
        with open("/proc/cpuinfo", encoding="ascii", errors="replace") as f:
            info = f.read(200_000)
    except OSError:
        info = ""
    if platform.machine() in ("x86_64", "AMD64") and " avx2" in info:
        flags.append("-mavx2")
    return tuple(flags)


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
    _fn: Any

    def __call__(self, poses: np.ndarray, deltas: np.ndarray) -> dict[str, np.ndarray]:
        """Legs and both ratios of checked float poses (N, 6) and deltas (N, 3)."""
        p = np.ascontiguousarray(poses, dtype=float)
        d = np.ascontiguousarray(deltas, dtype=float)
        n = p.shape[0]
        out = {"legs": np.empty((n, 9)), "det_hex_ratio": np.empty(n), "det_tri_ratio": np.empty(n)}
        ins = (ctypes.c_void_p * 2)(p.ctypes.data, d.ctypes.data)
        outs = (ctypes.c_void_p * 3)(*(a.ctypes.data for a in out.values()))
        if n:
            self._fn(ins, outs, n)
        return out


#: kernels of this process by cache folder and library key (None: none could be had there)
_KERNELS: dict[tuple[str, str], Kernel | None] = {}
#: library keys and sources by robot fingerprint (the source is built once per geometry)
_SOURCES: dict[str, tuple[str, str]] = {}
_NOTICE = {"given": False}


def _notice(message: str) -> None:
    if not _NOTICE["given"]:
        _NOTICE["given"] = True
        _LOG.warning("hybrid_opt: %s", message)


def kernel_source(robot: Robot) -> str:
    """The C source of ``robot``'s kernel (its geometry and home determinants are in it)."""
    import casadi as ca

    from hybrid_opt.kinematics._emit_c import batch_source
    from hybrid_opt.kinematics._symbolic import kinematics_expressions

    pose, delta = ca.SX.sym("pose", 6), ca.SX.sym("delta", 3)
    legs, det_hex, det_tri = kinematics_expressions(robot.geometry, pose, delta)
    outs = ca.cse([legs, det_hex / robot.det_hex_home, det_tri / robot.det_tri_home])
    return batch_source(ca.Function("kinematics", [pose, delta], outs), _ENTRY)


def _load(library: Path, compile_s: float) -> Kernel:
    fn = getattr(ctypes.CDLL(str(library)), _ENTRY)
    fn.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_long]
    fn.restype = ctypes.c_long
    return Kernel(library=library, compile_s=compile_s, _fn=fn)


def _build(source: str, cc: str, flags: tuple[str, ...], target: Path) -> float:
    """Compile ``source`` to ``target`` through a temporary folder beside it, renamed into
    place, with its digest recorded in ``target.sha256``; returns the time taken, s."""
    from hybrid_opt._runtime.atomic import replace_atomic, write_atomic

    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(dir=target.parent, prefix=".build-") as tmp:
        c_file = Path(tmp) / "kinematics_batch.c"
        write_atomic(c_file, source)
        part = Path(tmp) / (target.name + ".part")
        subprocess.run(
            [cc, *flags, str(c_file), "-o", str(part), "-lm"],
            check=True,
            capture_output=True,
            timeout=_COMPILE_TIMEOUT_S,
        )
        digest = _digest(part)
        replace_atomic(part, target)
    write_atomic(target.with_suffix(".sha256"), digest or "")
    return time.perf_counter() - t0


def _fingerprint(robot: Robot) -> str:
    """A digest of what a kernel depends on in ``robot``: its geometry and home determinants."""
    geo = robot.geometry
    h = hashlib.sha256()
    for name in ("base_joints", "platform_joints", "lower_joints", "upper_joints", "tool_offset"):
        h.update(np.ascontiguousarray(getattr(geo, name), dtype=float).tobytes())
    h.update(np.array([geo.h_hex, geo.h_tri, robot.det_hex_home, robot.det_tri_home]).tobytes())
    return h.hexdigest()


def kernel_for(robot: Robot, build: bool = True) -> Kernel | None:
    """``robot``'s compiled kernel: loaded from the cache folder, else compiled now (when
    ``build``); None when there is none to be had (no compiler, ``HYBRID_OPT_COMPILE=0``, an
    operation the emitter does not write, a failed compile or a folder that cannot be
    written: one notice in the log, numpy is used)."""
    from hybrid_opt._runtime.kernel_cache import cache_dir, compile_enabled
    from hybrid_opt.kinematics._emit_c import UnsupportedOperation

    if not compile_enabled():
        return None
    cc = _compiler()
    if cc is None:
        return None
    flags = _flags()
    mark = _fingerprint(robot)
    if mark not in _SOURCES:
        try:
            source = kernel_source(robot)
        except UnsupportedOperation as exc:
            _notice(f"kinematics kernel not written ({exc}): numpy is used")
            return None
        h = hashlib.sha256(source.encode())
        for part in (" ".join(flags), _compiler_id(cc), platform.machine()):
            h.update(b"\0" + part.encode())
        _SOURCES[mark] = (h.hexdigest()[:24], source)
    key, source = _SOURCES[mark]
    folder = cache_dir()
    if (str(folder), key) in _KERNELS:  # loaded, or failed in this process (not tried again)
        return _KERNELS[(str(folder), key)]
    target = folder / f"{_ENTRY}-{key}.so"
    try:
        recorded = target.with_suffix(".sha256")
        if target.is_file() and recorded.is_file() and _digest(target) == recorded.read_text():
            kernel = _load(target, 0.0)
        elif build:
            target.parent.mkdir(parents=True, exist_ok=True)
            kernel = _load(target, _build(source, cc, flags, target))
        else:
            return None
    except (OSError, subprocess.SubprocessError) as exc:
        _notice(f"kinematics kernel not compiled ({type(exc).__name__}: {exc}): numpy is used")
        kernel = None
    _KERNELS[(str(folder), key)] = kernel
    return kernel


def legs_and_ratios(
    robot: Robot, poses, delta=0.5, *, any_delta: bool = False, compiled: bool | None = None
) -> dict[str, np.ndarray]:
    """Legs and both ratios, as :meth:`Robot.evaluate <hybrid_opt.kinematics.Robot.evaluate>`,
    by the compiled kernel for large batches and numpy otherwise.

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
        None: the kernel for N >= :data:`COMPILED_MIN` when one can be had; True: the kernel
        whatever N (numpy when none can be had); False: numpy.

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
    want = (n >= COMPILED_MIN) if compiled is None else compiled
    kernel = kernel_for(robot) if want else None
    if kernel is None:
        return robot.evaluate(p, delta, any_delta=any_delta)
    return kernel(p, as_deltas(delta, n, bounded=not any_delta))
