"""The optimal planner's NLP declared once: each variable and constraint block appended with
its bounds (and, for a variable, its initial value), so that the bound vectors, the initial
point and the unpacking of a solution all follow from the one list (the pattern of CasADi's
``direct_multiple_shooting.py`` example: w, lbw, ubw, w0)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

if TYPE_CHECKING:
    from hybrid_opt.problem import Problem

__all__ = ["Block", "Bound", "Declaration", "constant"]

#: a bound as a function of the problem (broadcast to the block's shape)
Bound = Callable[["Problem"], Any]


@dataclass(frozen=True)
class Block:
    """A variable or constraint block: its name, shape and bounds (functions of the problem,
    broadcast to the shape) and, for a variable, its initial value (a function of the planner's
    seed)."""

    name: str
    shape: tuple[int, int]
    lower: Bound
    upper: Bound
    initial: Callable[[Any], Any] | None = None
    #: one column per constraint point (a warm start carries such a block's columns over
    #: to the same points of a later round's NLP)
    per_point: bool = False

    @property
    def size(self) -> int:
        return self.shape[0] * self.shape[1]

    def flat(self, value) -> np.ndarray:
        """A value broadcast to the block's shape (a vector of its size: in column-major
        order), flattened in CasADi's (column-major) order."""
        v = np.asarray(value, dtype=float)
        if v.ndim == 1 and v.size == self.size:
            v = v.reshape(self.shape, order="F")
        return np.broadcast_to(v, self.shape).ravel(order="F")


class Declaration:
    """The NLP's variables and constraints, each appended once with its bounds (and initial
    value): bounds, the initial point and the unpacking follow from the one list."""

    def __init__(self):
        self.variables: list[Block] = []
        self.constraints: list[Block] = []
        self.x: list[ca.MX] = []
        self.g: list[ca.MX] = []

    def variable(
        self, name: str, sym: ca.MX, lower: Bound, upper: Bound, initial, per_point=False
    ) -> ca.MX:
        self.variables.append(Block(name, sym.shape, lower, upper, initial, per_point))
        self.x.append(ca.vec(sym))
        return sym

    def constraint(self, name: str, expr: ca.MX, lower: Bound, upper: Bound) -> None:
        """A constraint block: one column per constraint point."""
        self.constraints.append(Block(name, expr.shape, lower, upper, per_point=True))
        self.g.append(ca.vec(expr))

    def bounds(self, problem: Problem) -> dict[str, np.ndarray]:
        def stack(blocks, side):
            return np.concatenate([b.flat(getattr(b, side)(problem)) for b in blocks])

        return {
            "lbx": stack(self.variables, "lower"),
            "ubx": stack(self.variables, "upper"),
            "lbg": stack(self.constraints, "lower"),
            "ubg": stack(self.constraints, "upper"),
        }

    def initial(self, seed) -> np.ndarray:
        return np.concatenate([b.flat(b.initial(seed)) for b in self.variables])

    def unpack(self, x: np.ndarray, blocks: str = "variables") -> dict[str, np.ndarray]:
        """A vector of the variables' (or the constraints') size, block by block."""
        out, k = {}, 0
        for b in getattr(self, blocks):
            out[b.name] = x[k : k + b.size].reshape(b.shape, order="F")
            k += b.size
        return out

    def carry(
        self, blocks: str, old: dict[str, np.ndarray], columns: np.ndarray, fill
    ) -> np.ndarray:
        """A vector for this NLP from another's blocks ``old`` (same names) whose constraint
        points are this one's ``columns``: per-point blocks are copied into those columns,
        the others whole; ``fill(block)`` gives every value first (the seed's primal values,
        or zero multipliers)."""
        parts = []
        for b in getattr(self, blocks):
            value = np.array(np.broadcast_to(fill(b), b.shape), dtype=float)
            prev = old.get(b.name)
            if prev is not None and b.per_point:
                value[:, columns] = prev
            elif prev is not None and prev.shape == b.shape:
                value = prev
            parts.append(value.ravel(order="F"))
        return np.concatenate(parts)


def constant(value) -> Bound:
    return lambda problem: value
