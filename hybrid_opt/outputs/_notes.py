"""The lines ``hybrid-opt solve`` prints under its table: why a method gives no plan.

One line per distinct reason, naming every method it holds for: an infeasible problem's
proof, which every method returns, is printed once (``nominal, greedy, optimal,
optimal_fast: infeasible: proven infeasible: ...``), not once a method.
"""

from __future__ import annotations

__all__ = ["reason_lines"]


def reason_lines(summaries: dict[str, dict]) -> list[str]:
    """Why each method that gives no timed plan gives none, one line per distinct reason.

    Parameters
    ----------
    summaries : dict
        Method -> its ``summary.json`` entry (``certified``, ``status``, ``reason`` and,
        when timing was asked for, ``timing``).

    Returns
    -------
    list of str
        ``"<methods>: <status>: <reason>"`` for the methods that are not certified and
        ``"<methods>: not timed: <why>"`` for certified ones that could not be timed, the
        methods comma-separated in their order, the lines in the order of their first
        method; empty when every method is certified and timed (or timing was not asked
        for).
    """
    groups: dict[str, list[str]] = {}
    for method, s in summaries.items():
        if not s.get("certified"):
            text = f"{s.get('status')}: {s.get('reason')}"
        elif s.get("timing", "ok") != "ok":
            text = str(s["timing"])
        else:
            continue
        groups.setdefault(text, []).append(method)
    return [f"{', '.join(methods)}: {text}" for text, methods in groups.items()]
