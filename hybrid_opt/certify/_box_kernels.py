"""The plain enclosures of the batched Delta proofs compiled: the same interval arithmetic in C.

:func:`~hybrid_opt.certify._plain_enclosures.leg_enclosure` and
:func:`~hybrid_opt.certify._plain_enclosures.plain_kinematics` run on the symbolic intervals
of :mod:`hybrid_opt.kinematics._interval_symbolic`, which write every interval operation's
formulas (outward rounding included) as a CasADi ``SX`` program of one box: inputs the pose
(6, mm and rad, a point) and the Delta box's ends (1 scalar or 3 per freedom), outputs the
enclosures' ends. The kernel cache compiles its batch form (the geometry is a constant in
it) like every kernel: loaded from the cache, else compiled in the background while numpy
evaluates, looked up again every few seconds until it is in
(:func:`~hybrid_opt._runtime.kernel_cache.batched_later`; not the quick compiler's library,
slower than numpy here). The compiled program evaluates the numpy enclosures' own
operations in the same order in IEEE double arithmetic, so on finite boxes its bounds are
theirs (equal values; a zero bound's sign may differ, as fmin and fmax break ties unlike
numpy's minimum, and nothing compares signs; tested). Where a product meets ``0 * inf`` it
is tighter than numpy, and sound (that module's docstring).

A kernel is ~5 times numpy's speed for the legs (4,400 instructions a box) and ~9 times for
the plain test (12,600), measured on 20,000 boxes: 0.62 against 3.05 us and 1.44 against
13.2 us a box.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hybrid_opt.certify._plain_enclosures import leg_enclosure, plain_kinematics
from hybrid_opt.kinematics import (
    SYM_INTERVAL_OPS,  # imported here, before the sources are read for their digest
    Interval,
    SymInterval,
    kernel_digest,
    literal,
    sym_concatenate,
)

if TYPE_CHECKING:
    import casadi as ca

    from hybrid_opt._runtime.batch_kernel import BatchKernel

__all__ = ["BOX_KERNEL_MIN", "box_function", "leg_bounds", "plain_bounds", "prepare_box_kernels"]

#: a test of fewer boxes runs in numpy unless this process has the kernel already (its first
#: lookup builds the program, about 0.3 s)
BOX_KERNEL_MIN = 512

#: the programs of this process, by (robot digest, kind, Delta size)
_FUNCTIONS: dict[tuple[str, str, int], ca.Function] = {}


def box_function(robot, kind: str, d: int) -> ca.Function:
    """The program of one box: ``(pose[6], delta_lo[d], delta_hi[d]) -> ...``.

    Parameters
    ----------
    robot : Robot
    kind : {"legs", "plain"}
        ``legs``: ``(legs_lo[9], legs_hi[9])`` mm; ``plain``: those and ``det_hex[2]`` (mm^3)
        and ``det_tri[2]`` (mm^2), each ``[lo, hi]``.
    d : {1, 3}
        A scalar Delta (one interval for all three freedoms) or (z, alpha, beta).
    """
    key = (kernel_digest(robot), kind, d)
    if key not in _FUNCTIONS:
        from hybrid_opt._runtime import kernel_cache

        name = f"{kind}_box{d}"
        parts = None if _SOURCES is None else [_SOURCES, key[0], name]
        _FUNCTIONS[key] = kernel_cache.remembered(name, parts, lambda: _build(robot, kind, d, name))
    return _FUNCTIONS[key]


def _sources() -> str | None:
    """A digest of the source files that write the programs, read when this module is
    imported, once the modules that build them are (the kinematics package: the model, the
    interval arithmetic and its symbolic form; the enclosures; this module): an edit or an
    upgrade after that is not taken for the code this process runs. None where a source
    cannot be read (an installation without them): the programs are then built, not kept."""
    import hashlib

    here = Path(__file__).resolve().parent
    files = sorted((here.parent / "kinematics").glob("*.py"))
    files += [here / "_plain_enclosures.py", here / "_box_kernels.py"]
    h = hashlib.sha256()
    try:
        for f in files:
            h.update(f.name.encode() + b"\0" + f.read_bytes() + b"\0")
    except OSError:
        return None
    return h.hexdigest() if files[:-2] else None


def _build(robot, kind: str, d: int, name: str) -> ca.Function:
    """:func:`box_function`'s program, built."""
    import casadi as ca

    with literal():
        pose = ca.SX.sym("pose", 6)
        dlo, dhi = ca.SX.sym("delta_lo", d), ca.SX.sym("delta_hi", d)
        pts = tuple(SymInterval.point(pose[k]) for k in range(6))
        if d == 1:
            x = SymInterval(dlo[0], dhi[0])
            delta = (x, x, x)  # one quantity, as the numpy tests take it
        else:
            delta = tuple(SymInterval(dlo[j], dhi[j]) for j in range(3))
        geo = robot.geometry
        if kind == "legs":
            legs = leg_enclosure(geo, pts, delta, SYM_INTERVAL_OPS, sym_concatenate)
            outs = [legs.lo, legs.hi]
        else:
            legs, dh, dt = plain_kinematics(geo, pts, delta, SYM_INTERVAL_OPS, sym_concatenate)
            outs = [legs.lo, legs.hi, ca.vertcat(dh.lo, dh.hi), ca.vertcat(dt.lo, dt.hi)]
        return ca.Function(name, [pose, dlo, dhi], ca.cse(outs))


def _kernel(robot, kind: str, d: int, boxes: int) -> BatchKernel | None:
    """The compiled kernel of :func:`box_function`, when at hand (see the module): not the
    quick compiler's (tcc's plain doubles took 93 us a box of the plain test, numpy 10), and
    looked up for a first time only for :data:`BOX_KERNEL_MIN` boxes or more."""
    from hybrid_opt._runtime import kernel_cache

    place = (str(kernel_cache.cache_dir()), kernel_digest(robot), kind, d)
    return kernel_cache.batched_later(
        place, lambda: box_function(robot, kind, d), ask=boxes >= BOX_KERNEL_MIN
    )


def prepare_box_kernels(robot, per_freedom: bool) -> None:
    """Look both kernels of a Delta mode up now (compiled here when the cache lacks them in
    ``now`` mode): for a parent process whose workers would each compile them at once."""
    d = 3 if per_freedom else 1
    for kind in ("legs", "plain"):
        _kernel(robot, kind, d, BOX_KERNEL_MIN)


def leg_bounds(robot, poses: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> Interval | None:
    """:func:`~hybrid_opt.certify._plain_enclosures.leg_enclosure` of M boxes by the kernel.

    Parameters
    ----------
    robot : Robot
    poses : np.ndarray, shape (M, 6)
        mm, rad.
    lo, hi : np.ndarray, shape (M, d)
        The Delta boxes (d = 1: one scalar Delta).

    Returns
    -------
    Interval or None
        The nine legs (9, M), mm; None where no kernel is at hand (evaluate in numpy).
    """
    kernel = _kernel(robot, "legs", lo.shape[1], lo.shape[0])
    if kernel is None:
        return None
    legs_lo, legs_hi = kernel(poses, lo, hi)
    return Interval(legs_lo.T, legs_hi.T)


def plain_bounds(
    robot, poses: np.ndarray, lo: np.ndarray, hi: np.ndarray
) -> tuple[Interval, Interval, Interval] | None:
    """:func:`~hybrid_opt.certify._plain_enclosures.plain_kinematics` of M boxes by the kernel
    (arguments as :func:`leg_bounds`): the legs (9, M) mm, ``det H`` (M,) mm^3 and ``det J_T``
    (M,) mm^2; None where no kernel is at hand."""
    kernel = _kernel(robot, "plain", lo.shape[1], lo.shape[0])
    if kernel is None:
        return None
    legs_lo, legs_hi, dh, dt = kernel(poses, lo, hi)
    return (
        Interval(legs_lo.T, legs_hi.T),
        Interval(dh[:, 0], dh[:, 1]),
        Interval(dt[:, 0], dt[:, 1]),
    )


#: the digest of :func:`_sources`, taken at import, after the modules that write the programs
_SOURCES = _sources()
