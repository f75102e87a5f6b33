"""The check of a ``problem`` argument at the top of each public entry point above this layer
(planners, certification, timing, runs)."""

from __future__ import annotations

from hybrid_opt.kinematics import require
from hybrid_opt.problem._validated import Problem

__all__ = ["require_problem"]


def require_problem(problem, name: str = "problem") -> None:
    """Refuse anything but a :class:`~hybrid_opt.problem.Problem`.

    Raises
    ------
    InputError
        ``problem`` is not a Problem (a file name, None, a dict): the message names ``name``.
    """
    require(problem, Problem, name, "a Problem (hybrid_opt.load_problem(file))")
