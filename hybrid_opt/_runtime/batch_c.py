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
receives output ``k`` in the same layout; it returns ``n``.
:class:`~hybrid_opt._runtime.batch_kernel.BatchKernel` calls a compiled one with numpy
arrays (:func:`hybrid_opt._runtime.kernel_cache.batched` builds, caches and loads them).
"""

from __future__ import annotations

import functools
import math
import platform

import casadi as ca

__all__ = [
    "LANES",
    "UnsupportedOperation",
    "batch_flags",
    "batch_source",
    "dense_sizes",
    "entry_name",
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
_LIBM = {
    ca.OP_SQRT: "sqrt",
    ca.OP_SIN: "sin",
    ca.OP_COS: "cos",
    ca.OP_FLOOR: "floor",
    ca.OP_CEIL: "ceil",
}
#: comparisons and logic: CasADi's truth values are the doubles 1 and 0 (a mask of the bits of
#: 1.0 in the vector form), of the operands ``x`` and ``y``
_TRUTH = {
    ca.OP_LT: "{x} < {y}",
    ca.OP_LE: "{x} <= {y}",
    ca.OP_AND: "({x} != 0.0) & ({y} != 0.0)",
    ca.OP_OR: "({x} != 0.0) | ({y} != 0.0)",
    ca.OP_NOT: "{x} == 0.0",
}
#: C's fmin and fmax (a nan operand gives the other) as the virtual machine evaluates them
#: (``x`` on a tie, so fmin(-0.0, 0.0) is -0.0): the choice of ``x`` where this holds, else
#: ``y``, the same in both forms, without a library call
_CHOOSE_X = {ca.OP_FMIN: "({x} <= {y}) | ({y} != {y})", ca.OP_FMAX: "({x} >= {y}) | ({y} != {y})"}


class UnsupportedOperation(ValueError):
    """The function uses an operation the emitter does not write (the caller keeps numpy)."""


def _literal(value: float) -> str:
    """A C double literal of exactly ``value`` (hexadecimal: no decimal rounding)."""
    if math.isnan(value):
        return "NAN"
    if math.isinf(value):
        return "INFINITY" if value > 0 else "(-INFINITY)"
    return f"({value.hex()})"


def dense_sizes(fn: ca.Function) -> tuple[list[int], list[int]]:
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
            open_ = {key: v for key, v in open_.items() if key[1] != dst}
    return pairs


def _statement(
    fn: ca.Function, k: int, ins: list[int], outs: list[int], pairs, vector: bool = True
) -> str:
    """Instruction ``k`` of ``fn`` as C: on vectors of :data:`LANES` points (``vector``), or
    on one point in plain doubles (a compiler without vector extensions or loop optimisation,
    the Tiny C Compiler); the same operations either way (arithmetic reads alike on both)."""
    op = fn.instruction_id(k)
    dst = fn.instruction_output(k)
    src = fn.instruction_input(k)
    lanes = "for (j = 0; j < LANES; ++j) " if vector else ""
    at = "[j]" if vector else ""  # one lane of a vector; a double is itself
    if op == ca.OP_INPUT:
        arg, nz = src
        row = f"j * {ins[arg]} + " if vector else ""
        return f"{lanes}w{dst[0]}{at} = in{arg}[{row}{nz}];"
    if op == ca.OP_OUTPUT:
        res, nz = dst
        row = f"j * {outs[res]} + " if vector else ""
        return f"{lanes}out{res}[{row}{nz}] = w{src[0]}{at};"
    if op == ca.OP_CONST:
        c = _literal(float(fn.instruction_constant(k)))
        return f"w{dst[0]} = (vd){{{', '.join([c] * LANES)}}};" if vector else f"w{dst[0]} = {c};"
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
        names = (f"w{dst[0]}{at}", f"t{k}{at}")
        sin_, cos_ = names if op == ca.OP_SIN else names[::-1]
        return (
            f"{'vd' if vector else 'double'} t{k}; {lanes}{{ double s, c; "
            f"sincos(w{src[0]}{at}, &s, &c); {sin_} = s; {cos_} = c; }}"
        )
    if op in _LIBM:
        return f"{lanes}w{dst[0]}{at} = {_LIBM[op]}(w{src[0]}{at});"
    if op == ca.OP_FABS:  # the sign bit cleared
        if vector:
            return f"w{dst[0]} = (vd)((vl)w{src[0]} & ABS_BITS);"
        return f"w{dst[0]} = fabs(w{src[0]});"
    if op in _TRUTH or op in _CHOOSE_X or op == ca.OP_IF_ELSE_ZERO:
        x = f"w{src[0]}"
        y = f"w{src[1]}" if op != ca.OP_NOT else "0"
        if op == ca.OP_IF_ELSE_ZERO:  # x ? y : 0
            if vector:
                return f"w{dst[0]} = (vd)((vl){y} & ({x} != 0.0));"
            return f"w{dst[0]} = ({x} != 0.0) ? {y} : 0.0;"
        test = (_TRUTH.get(op) or _CHOOSE_X[op]).format(x=x, y=y)
        if op in _CHOOSE_X:
            if vector:
                return f"{{ vl m = {test}; w{dst[0]} = (vd)(((vl){x} & m) | ((vl){y} & ~m)); }}"
            return f"w{dst[0]} = ({test.replace('|', '||')}) ? {x} : {y};"
        if vector:
            return f"w{dst[0]} = (vd)(({test}) & ONE_BITS);"
        return f"w{dst[0]} = ({test.replace('&', '&&').replace('|', '||')}) ? 1.0 : 0.0;"
    raise UnsupportedOperation(f"operation {op} of {fn.name()} is not emitted")


def batch_source(fn: ca.Function, name: str, vector: bool = True) -> str:
    """C source of ``fn`` (an SX function of dense column vectors) over a batch of points.

    Parameters
    ----------
    fn : casadi.Function
        An ``SXFunction``; its constants are written exactly.
    name : str
        The C name of the entry point (see the module's docstring).
    vector : bool
        :data:`LANES` points per step in GCC's vector extensions (SIMD); without, one point
        per step in plain doubles, for a compiler without them (the Tiny C Compiler): the
        same operations, the same numbers.

    Returns
    -------
    str
        A translation unit needing only ``<math.h>`` (with GNU's ``sincos``) and ``<string.h>``.

    Raises
    ------
    UnsupportedOperation
        ``fn`` is not an SX function of dense vectors, or uses an operation not written
        (only +, -, *, /, square, doubling, negation, sqrt, sin, cos, floor, ceil, fabs,
        fmin, fmax, <, <=, and, or, not, if-else-zero, constants).
    """
    if fn.class_name() != "SXFunction":
        raise UnsupportedOperation(f"{fn.name()} is not an SX function")
    ins, outs = dense_sizes(fn)
    pairs = _sincos_pairs(fn)
    body = [_statement(fn, k, ins, outs, pairs, vector) for k in range(fn.n_instructions())]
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
    typedef = (
        "typedef double vd __attribute__((vector_size(LANES * sizeof(double))));\n"
        "typedef long vl __attribute__((vector_size(LANES * sizeof(double))));\n"
        f"#define ABS_BITS ((vl){{{', '.join(['0x7fffffffffffffffL'] * LANES)}}})\n"
        f"#define ONE_BITS ((vl){{{', '.join(['0x3ff0000000000000L'] * LANES)}}})\n"
        if vector
        else ""
    )
    kind = "vd" if vector else "double"
    return f"""/* {fn.name()} over a batch, generated from its CasADi instruction list */
#define _GNU_SOURCE
#include <math.h>
#include <string.h>

#define LANES {LANES if vector else 1}
{typedef}
static void block({in_params}, {out_params}) {{
  {kind} {work};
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
