"""The planners by method name, and the method names a request stands for."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from functools import partial
from typing import TYPE_CHECKING

from hybrid_opt.errors import InputError
from hybrid_opt.planners._greedy import plan_greedy
from hybrid_opt.planners._nominal import plan_nominal
from hybrid_opt.planners._optimal import plan_optimal
from hybrid_opt.results import PlanResult

if TYPE_CHECKING:
    from hybrid_opt.problem import Problem

__all__ = ["PLANNERS", "Planner", "UnknownMethodError", "methods_for"]

Planner = Callable[["Problem"], PlanResult]

#: the planners by method name; ``all`` runs nominal, greedy, optimal and optimal_fast
PLANNERS: dict[str, Planner] = {
    "nominal": plan_nominal,
    "greedy": plan_greedy,
    "optimal": plan_optimal,
    "optimal_fast": partial(plan_optimal, objective="fast"),
}


class UnknownMethodError(InputError):
    """A method name that is not in :data:`PLANNERS` (nor ``all``)."""


def methods_for(problem: Problem, methods: str | Iterable[str] = "all") -> list[str]:
    """The method names a request stands for, in order.

    ``all`` is nominal, greedy, optimal and, when the problem's objective is not already
    ``fast``, ``optimal_fast`` (the optimal planner with ``objective: fast``).

    Raises
    ------
    UnknownMethodError
        A name not in :data:`PLANNERS` (nor ``all``), or no name at all (an empty list: a
        run that plans nothing).
    """
    if isinstance(methods, str):
        names = [methods]
    elif isinstance(methods, Iterable) and not isinstance(methods, bytes | bytearray):
        names = list(methods)
    else:
        raise UnknownMethodError(f"method: must be a name or a list of names, got {methods!r}")
    out: list[str] = []
    for name in names:
        if not isinstance(name, str):
            raise UnknownMethodError(f"method: must be a name, got {name!r}")
        if name == "all":
            out += ["nominal", "greedy", "optimal"]
            if problem.objective != "fast":
                out.append("optimal_fast")
        elif name in PLANNERS:
            out.append(name)
        else:
            known = ", ".join([*PLANNERS, "all"])
            raise UnknownMethodError(f"method: unknown method {name!r} (known: {known})")
    if not out:
        known = ", ".join([*PLANNERS, "all"])
        raise UnknownMethodError(f"methods: name at least one method (known: {known}), got none")
    return list(dict.fromkeys(out))
