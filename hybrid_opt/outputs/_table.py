"""The side-by-side table of the methods that ``hybrid-opt solve`` prints and report.html shows.

One row per figure of ``summary.json`` (units in the labels: mm, s, N); one column per
method; the force rows only where the robot has force limits, the joint-angle rows only where
it has joint limits and the clearance rows only where it has a leg diameter. A cell is one word
(no spaces), so the text table and the HTML table hold the same cells.
"""

from __future__ import annotations

import math

__all__ = ["comparison_rows", "comparison_table"]


def _number(key: str, digits: int):
    def cell(m: dict) -> str:
        value = m.get(key)
        return "-" if value is None else f"{value:.{digits}f}"

    return cell


def _rows():
    return [
        ("certified", lambda m: "yes" if m["certified"] else "NO"),
        ("status", lambda m: m["status"]),
        ("min stroke margin (mm)", lambda m: f"{m['min_stroke_margin']:.3f}"),
        ("min det_hex_ratio", lambda m: f"{m['min_det_hex_ratio']:.4f}"),
        ("min det_tri_ratio", lambda m: f"{m['min_det_tri_ratio']:.4f}"),
        ("max offset (mm)", lambda m: f"{m['max_offset']:.3f}"),
        ("max delta step", lambda m: f"{m['max_delta_step']:.4f}"),
        ("max leg step (mm)", lambda m: f"{max(m['max_leg_step']):.3f}"),
        ("solve time (s)", lambda m: f"{m['solve_time_s']:.3f}"),
        ("objective", lambda m: m.get("objective") or "-"),
        ("duration (s)", _number("duration_s", 3)),
        ("time law", _time_law),
        ("naive duration (s)", _number("duration_naive_s", 3)),
        ("lower bound (s)", _number("duration_lower_bound_s", 3)),
    ]


def _time_law(m: dict) -> str:
    """How the written profile was timed: ``jerk-limited`` (the jerk stage), ``TOPP-RA``
    (speed and acceleration limits), ``-`` when not timed."""
    if m.get("duration_s") is None:
        return "-"
    return "jerk-limited" if "duration_jerk_free_s" in m else "TOPP-RA"


def _force_rows():
    """The static and moving largest ``|f| / f_max`` and the proof's least force reserve
    (``certificate.min_lower_bound.force``, N: cap less the largest proven |f|)."""

    def reserve(m: dict) -> str:
        value = (m.get("certificate") or {}).get("min_lower_bound", {}).get("force")
        return "-" if value is None else f"{value:.1f}"

    return [
        ("max force / f_max", _number("max_force_ratio", 3)),
        ("moving force / f_max", _number("max_dynamic_force_ratio", 3)),
        ("force reserve (N)", reserve),
    ]


def _bound(key: str, digits: int, scale: float = 1.0):
    """The proof's least reserve ``certificate.min_lower_bound[key]`` times ``scale``."""

    def cell(m: dict) -> str:
        value = (m.get("certificate") or {}).get("min_lower_bound", {}).get(key)
        return "-" if value is None else f"{value * scale:.{digits}f}"

    return cell


def _joint_rows():
    """The largest joint angle over the dense check (deg) and the proof's least reserve to
    the joint limits (``certificate.min_lower_bound.joint_angle``, rad, shown in deg)."""
    return [
        ("max joint angle (deg)", _number("max_joint_angle_deg", 2)),
        ("joint angle reserve (deg)", _bound("joint_angle", 2, 180.0 / math.pi)),
    ]


def _clearance_rows():
    """The smallest clearance over the dense check (axis distance less the leg diameter, mm)
    and the proof's least reserve over ``margins.clearance`` (``min_lower_bound.clearance``,
    mm)."""
    return [
        ("min clearance (mm)", _number("min_clearance", 3)),
        ("clearance reserve (mm)", _bound("clearance", 3)),
    ]


def comparison_rows(summaries: dict[str, dict]) -> tuple[list[str], list[tuple[str, list[str]]]]:
    """The table's methods and rows: ``(methods, [(label, [cell per method]), ...])``.

    ``summaries`` maps each method to its ``summary.json`` entry.
    """
    methods = list(summaries)
    rows = _rows()
    if any("max_force_ratio" in s for s in summaries.values()):
        rows += _force_rows()
    if any("max_joint_angle_deg" in s for s in summaries.values()):
        rows += _joint_rows()
    if any("min_clearance" in s for s in summaries.values()):
        rows += _clearance_rows()
    return methods, [(label, [cell(summaries[m]) for m in methods]) for label, cell in rows]


def comparison_table(summaries: dict[str, dict]) -> str:
    """The table as the text ``hybrid-opt solve`` prints (labels left, cells right-aligned)."""
    methods, rows = comparison_rows(summaries)
    w0 = max(len(label) for label, _ in rows)
    lines = [" " * w0 + "".join(f"  {m:>12}" for m in methods)]
    for label, cells in rows:
        lines.append(f"{label:<{w0}}" + "".join(f"  {c:>12}" for c in cells))
    return "\n".join(lines)
