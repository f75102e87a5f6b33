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
"""

from __future__ import annotations

import math

import casadi as ca

__all__ = ["LANES", "UnsupportedOperation", "batch_source"]

#: points evaluated together in one step of the loop (four doubles: one AVX register)
LANES = 4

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
        (only +, -, *, /, square, negation, sqrt, sin, cos, constants).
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
