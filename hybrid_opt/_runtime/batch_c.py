"""C source of a CasADi ``SX`` function evaluated over a batch, several points per step.

The emitter reads the function's own instruction list (the expression graph the model builds,
:mod:`hybrid_opt.kinematics._symbolic`) and writes each instruction once, on a vector of
:data:`LANES` points (GCC vector extensions): additions, products, quotients and negations
are then SIMD instructions; ``sqrt``, ``sin`` and ``cos`` call the C library lane by lane.
Every operation is IEEE 754 double arithmetic rounded to nearest, the same as numpy's on the
same expression (compile without ``-ffast-math`` and with ``-ffp-contract=off``: no fused
multiply-add).

The generated entry point is::

    long NAME(const double **in, double **out, long n)

``in[k]`` holds ``n`` points of input ``k`` row by row (shape (n, nnz_k), C order), ``out[k]``
receives output ``k`` in the same layout; it returns ``n``. :class:`BatchKernel` calls a
compiled one with numpy arrays (:func:`hybrid_opt._runtime.kernel_cache.batched` builds,
caches and loads them).
"""

from __future__ import annotations

import ctypes
import functools
import math
import platform
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

__all__ = [
    "LANES",
    "BatchKernel",
    "UnsupportedOperation",
    "batch_flags",
    "batch_source",
    "entry_name",
    "load_batch",
]

#: points evaluated together in one step of the loop (four doubles: one AVX register)
LANES = 4


@functools.lru_cache(maxsize=1)
def batch_flags() -> tuple[str, ...]:
    """Compiler flags of a batch library: ``-O2`` without fused multiply-add (IEEE results,
    the virtual machine's and numpy's); AVX2 where the processor has it (the flags are part of
    a library's key, so a cache shared with a machine without AVX2 never hands it this
    library)."""
    flags = ["-O2", "-ffp-contract=off", "-shared", "-fPIC"]
    try:
        with open("/proc/cpuinfo", encoding="ascii", errors="replace") as f:
            info = f.read(200_000)
    except OSError:
        info = ""
    if platform.machine() in ("x86_64", "AMD64") and " avx2" in info:
        flags.append("-mavx2")
    return tuple(flags)


def entry_name(fn: ca.Function) -> str:
    """The C name of ``fn``'s batch entry point."""
    return f"{fn.name()}_batch"


_BINARY = {ca.OP_ADD: "+", ca.OP_SUB: "-", ca.OP_MUL: "*", ca.OP_DIV: "/"}
_LIBM = {ca.OP_SQRT: "sqrt", ca.OP_SIN: "sin", ca.OP_COS: "cos"}


class UnsupportedOperation(ValueError):
    """The function uses an operation the emitter does not write (the caller keeps numpy)."""


def _literal(value: float) -> str:
    """A C double literal of exactly ``value`` (hexadecimal: no decimal rounding)."""
    if math.isnan(value):
        return "NAN"
    if math.isinf(value):
        return "INFINITY" if value > 0 else "(-INFINITY)"
    return f"({value.hex()})"


def _dense_vectors(fn: ca.Function) -> tuple[list[int], list[int]]:
    """The sizes of ``fn``'s inputs and outputs, each a dense column vector."""
    sizes = []
    for sparsity in [fn.sparsity_in(k) for k in range(fn.n_in())] + [
        fn.sparsity_out(k) for k in range(fn.n_out())
    ]:
        if not (sparsity.is_dense() and sparsity.size2() == 1):
            raise UnsupportedOperation("inputs and outputs must be dense column vectors")
        sizes.append(sparsity.size1())
    return sizes[: fn.n_in()], sizes[fn.n_in() :]


def _sincos_pairs(fn: ca.Function) -> dict[int, int]:
    """Pairs (k_sin, k_cos) of a sine and a cosine of the same work entry, unchanged between
    them, both ways round: one ``sincos`` call serves both (glibc's sincos gives the same
    values as its sin and cos)."""
    pairs: dict[int, int] = {}
    open_: dict[tuple[int, int], int] = {}  # (op, source entry) -> instruction
    for k in range(fn.n_instructions()):
        op = fn.instruction_id(k)
        if op in (ca.OP_SIN, ca.OP_COS):
            src = fn.instruction_input(k)[0]
            other = ca.OP_COS if op == ca.OP_SIN else ca.OP_SIN
            first = open_.pop((other, src), None)
            if first is not None:
                pairs[first], pairs[k] = k, first
            else:
                open_[(op, src)] = k
        if op != ca.OP_OUTPUT:  # an entry written here ends the pairs reading it
            dst = fn.instruction_output(k)[0]
            open_ = {key: v for key, v in open_.items() if key[1] != dst or v == k}
    return pairs


def _statement(fn: ca.Function, k: int, ins: list[int], outs: list[int], pairs) -> str:
    op = fn.instruction_id(k)
    dst = fn.instruction_output(k)
    src = fn.instruction_input(k)
    lanes = "for (j = 0; j < LANES; ++j) "
    if op == ca.OP_INPUT:
        arg, nz = src
        return f"{lanes}w{dst[0]}[j] = in{arg}[j * {ins[arg]} + {nz}];"
    if op == ca.OP_OUTPUT:
        res, nz = dst
        return f"{lanes}out{res}[j * {outs[res]} + {nz}] = w{src[0]}[j];"
    if op == ca.OP_CONST:
        c = _literal(float(fn.instruction_constant(k)))
        return f"w{dst[0]} = (vd){{{', '.join([c] * LANES)}}};"
    if op in _BINARY:
        return f"w{dst[0]} = w{src[0]} {_BINARY[op]} w{src[1]};"
    if op == ca.OP_SQ:
        return f"w{dst[0]} = w{src[0]} * w{src[0]};"
    if op == ca.OP_NEG:
        return f"w{dst[0]} = -w{src[0]};"
    if op == ca.OP_TWICE:  # exact: 2 x and x + x round alike
        return f"w{dst[0]} = w{src[0]} + w{src[0]};"
    if op in (ca.OP_SIN, ca.OP_COS) and k in pairs:
        if pairs[k] < k:  # the partner's sincos left this value in t<partner>
            return f"w{dst[0]} = t{pairs[k]};"
        names = (f"w{dst[0]}[j]", f"t{k}[j]")
        sin_, cos_ = names if op == ca.OP_SIN else names[::-1]
        return (
            f"vd t{k}; {lanes}{{ double s, c; sincos(w{src[0]}[j], &s, &c); "
            f"{sin_} = s; {cos_} = c; }}"
        )
    if op in _LIBM:
        return f"{lanes}w{dst[0]}[j] = {_LIBM[op]}(w{src[0]}[j]);"
    raise UnsupportedOperation(f"operation {op} of {fn.name()} is not emitted")


def batch_source(fn: ca.Function, name: str) -> str:
    """C source of ``fn`` (an SX function of dense column vectors) over a batch of points.

    Parameters
    ----------
    fn : casadi.Function
        An ``SXFunction``; its constants are written exactly.
    name : str
        The C name of the entry point (see the module's docstring).

    Returns
    -------
    str
        A translation unit needing only ``<math.h>`` (with GNU's ``sincos``) and ``<string.h>``.

    Raises
    ------
    UnsupportedOperation
        ``fn`` is not an SX function of dense vectors, or uses an operation not written
        (only +, -, *, /, square, doubling, negation, sqrt, sin, cos, constants).
    """
    if fn.class_name() != "SXFunction":
        raise UnsupportedOperation(f"{fn.name()} is not an SX function")
    ins, outs = _dense_vectors(fn)
    pairs = _sincos_pairs(fn)
    body = [_statement(fn, k, ins, outs, pairs) for k in range(fn.n_instructions())]
    work = ", ".join(f"w{k}" for k in range(fn.sz_w()))
    in_params = ", ".join(f"const double *restrict in{k}" for k in range(len(ins)))
    out_params = ", ".join(f"double *restrict out{k}" for k in range(len(outs)))
    in_at = ", ".join(f"in[{k}] + i * {s}" for k, s in enumerate(ins))
    out_at = ", ".join(f"out[{k}] + i * {s}" for k, s in enumerate(outs))
    pad_in = "\n".join(
        f"    double b_in{k}[LANES * {s}];\n"
        f"    memset(b_in{k}, 0, sizeof b_in{k});\n"
        f"    memcpy(b_in{k}, in[{k}] + i * {s}, (size_t)(m * {s}) * sizeof(double));"
        for k, s in enumerate(ins)
    )
    pad_out = "\n".join(f"    double b_out{k}[LANES * {s}];" for k, s in enumerate(outs))
    copy_out = "\n".join(
        f"    memcpy(out[{k}] + i * {s}, b_out{k}, (size_t)(m * {s}) * sizeof(double));"
        for k, s in enumerate(outs)
    )
    b_in = ", ".join(f"b_in{k}" for k in range(len(ins)))
    b_out = ", ".join(f"b_out{k}" for k in range(len(outs)))
    lines = "\n  ".join(body)
    return f"""/* {fn.name()} over a batch, generated from its CasADi instruction list */
#define _GNU_SOURCE
#include <math.h>
#include <string.h>

#define LANES {LANES}
typedef double vd __attribute__((vector_size(LANES * sizeof(double))));

static void block({in_params}, {out_params}) {{
  vd {work};
  int j;
  {lines}
}}

long {name}(const double **in, double **out, long n) {{
  long i = 0;
  for (; i + LANES <= n; i += LANES) block({in_at}, {out_at});
  if (i < n) {{
    long m = n - i;
{pad_in}
{pad_out}
    block({b_in}, {b_out});
{copy_out}
  }}
  return n;
}}
"""


@dataclass(frozen=True)
class BatchKernel:
    """A compiled batch entry point, called with numpy arrays. It pickles as its library's
    path and entry point, loaded again where it is unpickled (as CasADi pickles an external
    function).

    Attributes
    ----------
    library : Path
        The shared library.
    entry : str
        The entry point's C name.
    sizes_in, sizes_out : tuple of int
        The length of each input and output vector (one point's).
    """

    library: Path
    entry: str
    sizes_in: tuple[int, ...]
    sizes_out: tuple[int, ...]
    _fn: Any = field(repr=False, compare=False)

    def __call__(self, *inputs) -> tuple[np.ndarray, ...]:
        """The outputs at ``n`` points, each (n, size_out), of inputs each (n, size_in)."""
        if len(inputs) != len(self.sizes_in):
            raise ValueError(f"{len(inputs)} inputs for a kernel of {len(self.sizes_in)}")
        arrays = [np.ascontiguousarray(a, dtype=float) for a in inputs]
        n = arrays[0].shape[0] if arrays else 0
        for a, size in zip(arrays, self.sizes_in, strict=True):
            if a.shape != (n, size):
                raise ValueError(f"an input of shape {a.shape}, not ({n}, {size})")
        outs = tuple(np.empty((n, size)) for size in self.sizes_out)
        if n:
            ins = (ctypes.c_void_p * len(arrays))(*(a.ctypes.data for a in arrays))
            res = (ctypes.c_void_p * len(outs))(*(a.ctypes.data for a in outs))
            self._fn(ins, res, n)
        return outs

    def __reduce__(self):
        return _opened, (self.library, self.entry, self.sizes_in, self.sizes_out)


def _opened(library, entry: str, sizes_in, sizes_out) -> BatchKernel:
    """``library``'s entry point ``entry`` (``OSError`` when it cannot be loaded or lacks it)."""
    try:
        fn = getattr(ctypes.CDLL(str(library)), entry)
    except AttributeError as exc:
        raise OSError(f"{Path(library).name} has no {entry}") from exc
    fn.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_long]
    fn.restype = ctypes.c_long
    return BatchKernel(Path(library), entry, tuple(sizes_in), tuple(sizes_out), fn)


def load_batch(library: Path, fn: ca.Function) -> BatchKernel:
    """Load the batch entry point of ``fn`` from ``library`` (``OSError`` when it cannot be
    loaded or lacks it)."""
    ins, outs = _dense_vectors(fn)
    return _opened(library, entry_name(fn), ins, outs)
