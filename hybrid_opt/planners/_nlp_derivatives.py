"""The optimal NLP's constraint Jacobian and Lagrangian Hessian, assembled from per-point
kernels differentiated once, symbolically.

Left to itself, CasADi differentiates a mapped per-point kernel by sweeping it in as many
directions as the point has variables, seeding *every* input of the kernel (the nominal
pose's too, whose seeds are zero at run time but symbolic in the sweep). The symbolic
Jacobian and Hessian of one point's kernel, with its identity seeds folded away, take far
fewer instructions (the default robot, scalar Delta: the ``fast`` objective's leg rates
2048 against 9430 for the Jacobian, 4748 against 17720 for the Hessian; the point kernel
4816 against 6593, 13820 against 20000). So :class:`Kernel` holds a kernel with its
Jacobian and Hessian functions, and :class:`Lifted` builds the NLP's ``jac_g`` and
``hess_lag`` (nlpsol's options) from them:

- every constraint is affine in the variables and the kernels' outputs (``g = G(x, y)``,
  checked when built), so ``dg/dx = G_x + G_y dy/dx`` and the Hessian of ``lam_g' g`` is
  the sum over the points of ``mu_k' d2y_k/dz_k2`` with ``mu = G_y' lam_g``;
- ``dy/dx`` is block-diagonal (each point's outputs depend on that point's variables only)
  and is placed from the mapped Jacobian's values; the Hessian's upper triangle likewise;
- the objective, which no kernel enters, keeps CasADi's own Hessian.

The kernels are ordinary CasADi functions (SX, or their compiled form from
:mod:`~hybrid_opt._runtime.kernel_cache`): nothing else is ever differentiated through them,
so a compiled library needs no derivatives of its own.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from hybrid_opt._runtime.kernel_cache import mapped

__all__ = ["Kernel", "Lifted", "differentiated"]


@dataclass(frozen=True)
class Kernel:
    """A per-point function with its derivatives in its first ``n_diff`` inputs.

    ``value``: ``(diff..., const...) -> (y_1, ..., y_s)``, each output a column;
    ``jacobian``: the same inputs ``-> J`` (R x D, sparse: R the outputs' rows stacked, D the
    differentiable inputs' rows stacked); ``hessian``: the same inputs and ``mu`` (R) ``->``
    the upper triangle of ``d2(mu' y)/dd2`` (D x D, sparse). The sparsity is the symbolic one:
    an entry that is zero at every point is not one of the NLP's (IPOPT's linear algebra
    grows with them).
    """

    value: ca.Function
    jacobian: ca.Function
    hessian: ca.Function
    n_diff: int

    def functions(self) -> tuple[ca.Function, ca.Function, ca.Function]:
        return self.value, self.jacobian, self.hessian

    def with_functions(self, value, jacobian, hessian) -> Kernel:
        return Kernel(value, jacobian, hessian, self.n_diff)


def differentiated(fn: ca.Function, n_diff: int) -> Kernel:
    """The :class:`Kernel` of an SX function whose first ``n_diff`` inputs are differentiated
    (the functions named ``<name>_jac`` and ``<name>_hess``)."""
    args = fn.sx_in()
    y = ca.vertcat(*fn.call(args))
    d = ca.vertcat(*args[:n_diff])
    mu = ca.SX.sym("mu", y.shape[0])
    return Kernel(
        fn,
        ca.Function(f"{fn.name()}_jac", args, [ca.jacobian(y, d)]),
        ca.Function(f"{fn.name()}_hess", [*args, mu], [ca.triu(ca.hessian(ca.dot(mu, y), d)[0])]),
        n_diff,
    )


@dataclass
class _Call:
    kernel: Kernel
    n: int
    diff: list[ca.MX]
    const: list[ca.MX]
    outputs: list[ca.MX]  # the placeholders, (rows_j, n) each


@dataclass
class Lifted:
    """The NLP's kernel calls: :meth:`call` gives placeholders for a mapped kernel's outputs;
    :meth:`problem` puts the kernels in their place and returns nlpsol's problem and its
    derivative options."""

    calls: list[_Call] = field(default_factory=list)

    def call(self, kernel: Kernel, n: int, diff: list[ca.MX], const: list[ca.MX]) -> list[ca.MX]:
        """Placeholders (one MX symbol per output, ``(rows, n)``) for ``kernel`` mapped over
        ``n`` points; each ``diff`` argument (rows, n) must be a selection of the NLP's
        variables, the ``const`` ones must not depend on them."""
        if len(diff) != kernel.n_diff:
            raise ValueError(f"{kernel.value.name()} differentiates {kernel.n_diff} inputs")
        k = len(self.calls)
        out = [
            ca.MX.sym(f"y{k}_{j}", kernel.value.size1_out(j), n)
            for j in range(kernel.value.n_out())
        ]
        self.calls.append(_Call(kernel, n, list(diff), list(const), out))
        return out

    def problem(self, x: ca.MX, p: ca.MX, f: ca.MX, g: ca.MX) -> tuple[dict, dict]:
        """``({"x", "p", "f", "g"}, options)``: ``g`` with the kernels in place of the
        placeholders, and ``jac_g`` and ``hess_lag`` assembled from the kernels' derivatives
        (with ``no_nlp_grad``: CasADi's gradient of the Lagrangian would differentiate the
        kernels)."""
        for c in self.calls:
            if any(ca.depends_on(arg, x) for arg in c.const):
                raise ValueError(f"{c.kernel.value.name()}: a constant input depends on x")
        ys = [y for c in self.calls for y in c.outputs]
        y_all = ca.vertcat(*[ca.vec(y) for y in ys])
        real = [out for c in self.calls for out in _mapped(c, c.kernel.value)]
        g_real = ca.substitute([g], ys, real)[0]

        g_x, g_y = ca.jacobian(g, x), ca.jacobian(g, y_all)
        if ca.depends_on(g_x, ca.vertcat(x, y_all)) or ca.depends_on(g_y, ca.vertcat(x, y_all)):
            raise ValueError("the NLP's constraints are not affine in its variables and kernels")
        nx = x.shape[0]
        jac_blocks, hess = [], ca.MX(nx, nx)
        lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", g.shape[0])
        mu = ca.mtimes(g_y.T, lam_g)
        offset = 0
        for c in self.calls:
            index = _variable_index(c, x)  # (D, n): each differentiable input's variable
            rows = [c.kernel.value.size1_out(j) for j in range(len(c.outputs))]
            size = sum(rows) * c.n
            jac_blocks.append(_jacobian_block(c, index, rows, nx))
            mu_call = mu[offset : offset + size]
            offset += size
            hess = hess + _hessian_block(c, index, rows, mu_call, nx)
        jac = g_x + ca.mtimes(g_y, ca.vertcat(*jac_blocks))
        hess = hess + lam_f * ca.triu(ca.hessian(f, x)[0])
        options = {
            "jac_g": ca.Function("jac_g", [x, p], [g_real, jac]),
            "hess_lag": ca.Function("hess_lag", [x, p, lam_f, lam_g], [hess]),
            "no_nlp_grad": True,
            "calc_lam_p": False,
        }
        return {"x": x, "p": p, "f": f, "g": g_real}, options


def _mapped(c: _Call, fn: ca.Function, *extra: ca.MX) -> list[ca.MX]:
    """``fn`` mapped over the call's points (on two threads on the virtual machine:
    :func:`~hybrid_opt._runtime.kernel_cache.mapped`)."""
    out = mapped(fn, c.n)(*c.diff, *c.const, *extra)
    return list(out) if isinstance(out, (list, tuple)) else [out]


def _variable_index(c: _Call, x: ca.MX) -> np.ndarray:
    """(D, n): the variable (index into x) of each differentiable input at each point."""
    parts = []
    for arg in c.diff:
        jac = ca.jacobian(ca.vec(arg), x)
        rows, cols = jac.sparsity().get_triplet()
        index = np.full(arg.numel(), -1)
        index[np.asarray(rows, dtype=int)] = cols
        try:  # a selection's Jacobian is constant ones (evalf: no symbol left in it)
            ones = bool(np.all(np.asarray(ca.evalf(jac.nz[:])) == 1.0))
        except RuntimeError:
            ones = False
        if len(rows) != arg.numel() or (index < 0).any() or not ones:
            raise ValueError(f"{c.kernel.value.name()}: an input is not a selection of variables")
        parts.append(index.reshape(arg.shape, order="F"))
    return np.vstack(parts)


def _placed(values: ca.MX, rows: np.ndarray, cols: np.ndarray, shape: tuple[int, int]) -> ca.MX:
    """A sparse MX of ``shape`` holding ``values`` (a column, one per (row, col) pair)."""
    order = np.lexsort((rows, cols))  # CasADi's column-major order of the nonzeros
    sp = ca.Sparsity.triplet(*shape, rows[order].tolist(), cols[order].tolist())
    if sp.nnz() != len(order):
        raise ValueError("a derivative's entries overlap")
    return ca.MX(sp, values[order.tolist()])


def _pattern(fn: ca.Function) -> tuple[np.ndarray, np.ndarray]:
    """The (row, column) of each nonzero of a function's one output, in CasADi's order."""
    rows, cols = fn.sparsity_out(0).get_triplet()
    return np.asarray(rows, dtype=int), np.asarray(cols, dtype=int)


def _nonzeros(fn_out: ca.MX) -> ca.MX:
    return ca.vec(fn_out.nz[:]) if fn_out.nnz() else ca.MX(0, 1)


def _jacobian_block(c: _Call, index: np.ndarray, rows: list[int], nx: int) -> ca.MX:
    """``dy/dx`` of one call's outputs (their rows in the order of the placeholders)."""
    jac = _nonzeros(_mapped(c, c.kernel.jacobian)[0])  # point by point, each in CSC order
    r_total = sum(rows)
    # the placeholder row of output row r at point k: its output's offset + r + rows_j k
    start = np.cumsum([0, *rows[:-1]])
    out_of = np.repeat(np.arange(len(rows)), rows)
    local = np.arange(r_total) - start[out_of]
    k = np.arange(c.n)
    y_row = (start[out_of] * c.n)[None, :] + local[None, :] + np.outer(k, np.asarray(rows)[out_of])
    r, d = _pattern(c.kernel.jacobian)
    return _placed(jac, y_row[:, r].ravel(), index[d, :].T.ravel(), (r_total * c.n, nx))


def _hessian_block(c: _Call, index: np.ndarray, rows: list[int], mu: ca.MX, nx: int) -> ca.MX:
    """The upper triangle of ``sum_k mu_k' d2y_k/dx2`` of one call (nx x nx)."""
    start = np.cumsum([0, *rows[:-1]]) * c.n
    # each point's multipliers, its outputs' rows stacked: (R, n)
    mu_points = ca.vertcat(
        *[ca.reshape(mu[s : s + r * c.n], r, c.n) for s, r in zip(start, rows, strict=True)]
    )
    hess = _nonzeros(_mapped(c, c.kernel.hessian, mu_points)[0])  # point by point
    a, b = _pattern(c.kernel.hessian)
    xa, xb = index[a, :].T, index[b, :].T  # (n, nnz)
    return _placed(hess, np.minimum(xa, xb).ravel(), np.maximum(xa, xb).ravel(), (nx, nx))
