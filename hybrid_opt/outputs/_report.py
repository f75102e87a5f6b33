"""``report.html``: one self-contained page that says whether a run's plan is safe to run.

It holds the problem (start, goal, margins, limits), the verdict, the comparison table of
the methods (the one ``hybrid-opt solve`` prints, :func:`hybrid_opt.outputs.comparison_table`), each
method's certificate (proven or not, its smallest proven lower bounds) and the reason of a
failure, the timing checks, links to each method's files (``summary.json``'s ``path_file`` and
``profile_file``: a path that is not certified marked as no plan), the figures that exist in
the folder (embedded as base64 PNG), a link to ``animation.html`` and any view that could
not be drawn. No script, no network.
"""

from __future__ import annotations

import base64
import html
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from hybrid_opt._runtime.atomic import write_atomic
from hybrid_opt.outputs._animation import ANIMATION_FILE
from hybrid_opt.outputs._table import comparison_rows

if TYPE_CHECKING:
    from hybrid_opt.problem import Problem

__all__ = ["FIGURES", "REPORT_FILE", "report_html", "write_report"]

REPORT_FILE = "report.html"
#: the figures of :mod:`hybrid_opt.outputs._figures`, in the report's order, with their captions
FIGURES = {
    "measures.png": "Singularity measures and the smallest stroke margin along u, margins in red",
    "profiles.png": "Time-optimal actuator lengths, speeds and accelerations, limits in red",
    "platforms.png": "Platform A and E centres along u (the paper's Figs. 3-8)",
    "delta.png": "The split factor Delta(u)",
    "forces.png": "Leg forces under the moving load against time, N; f_max in red, caps dashed",
    "task.png": "A task's platform E centre along every segment, waypoints as grey lines",
}
#: the units of the certificate's lower bounds in the report (the others are dimensionless or
#: in N)
_BOUND_UNITS = {"stroke": " mm", "offset": " mm", "clearance": " mm", "joint_angle": " rad"}
#: the method whose verdict decides the run (as for ``solve``'s exit code), when it was run
DECISIVE = "optimal"


def _e(value: Any) -> str:
    return html.escape(str(value))


def _num(v, nd: int = 3) -> str:
    if v is None:
        return "-"
    try:
        return f"{float(v):.{nd}f}"
    except (TypeError, ValueError):
        return _e(v)


def _vec(v, nd: int = 6) -> str:
    """Numbers of an array, comma-separated; one number when all nine (or three) agree."""
    flat = np.ravel(np.asarray(v, dtype=float))
    if flat.size > 3 and np.all(flat == flat[0]):
        return f"{flat[0]:.{nd}g} (all {flat.size})"
    return ", ".join(f"{x:.{nd}g}" for x in flat)


def _table_html(summaries: dict[str, dict]) -> str:
    methods, rows = comparison_rows(summaries)
    head = "".join(f"<th>{_e(m)}</th>" for m in methods)
    body = []
    for label, cells in rows:
        tds = []
        for m, c in zip(methods, cells, strict=True):
            cls = ""
            if label == "certified":
                cls = ' class="ok"' if summaries[m].get("certified") else ' class="bad"'
            tds.append(f'<td data-method="{_e(m)}"{cls}>{_e(c)}</td>')
        body.append(f'<tr data-row="{_e(label)}"><th>{_e(label)}</th>{"".join(tds)}</tr>')
    return (
        f'<table id="comparison"><thead><tr><th></th>{head}</tr></thead>'
        f"<tbody>{''.join(body)}</tbody></table>"
    )


def _verdict(summaries: dict[str, dict]) -> tuple[bool, str]:
    certified = [m for m, s in summaries.items() if s.get("certified")]
    timed = [m for m in certified if summaries[m].get("duration_s") is not None]
    if not certified:
        return False, (
            "NOT SAFE: no method gives a certified path. Do not run any of these paths on "
            "the machine."
        )
    best = DECISIVE if DECISIVE in certified else certified[0]
    dur = summaries[best].get("duration_s")
    timing = (
        f", timed at {dur:.3f} s within the actuator limits"
        if dur is not None
        else " (not timed: see its timing note)"
    )
    others = [m for m in summaries if m not in certified]
    tail = f" Not certified: {', '.join(others)} (do not run those)." if others else ""
    note = "" if timed else " No certified path has a verified time profile."
    return True, (
        f"Certified: {', '.join(certified)}. The {best} path is proven singularity-free for "
        f"every u (legs within the stroke margin, both ratios above their margins){timing}."
        f"{tail}{note}"
    )


def _problem_html(problem: Problem) -> str:
    body = "".join(f"<tr><th>{k}</th><td>{v}</td></tr>" for k, v in _problem_rows(problem))
    return f'<table id="problem">{body}</table>'


def _problem_rows(problem: Problem) -> list[tuple[str, str]]:
    """The problem's rows: (label with its unit, HTML of the value)."""
    m = problem.margins
    rows = [
        ("name", _e(problem.name)),
        ("source", _e(getattr(problem, "source", ""))),
        ("robot", _e(problem.robot.name)),
        ("start (mm, rad)", _vec(problem.start)),
        ("goal (mm, rad)", _vec(problem.goal)),
        ("samples", _e(problem.samples)),
        ("Delta (z, alpha, beta)", _vec(problem.delta)),
        ("Delta bounds", _vec(problem.delta_bounds)),
        ("stroke margin (mm)", f"{m.stroke:g}"),
        ("det_hex_ratio margin", f"{m.det_hex_ratio:g}"),
        ("det_tri_ratio margin", f"{m.det_tri_ratio:g}"),
        ("leg limits (mm)", f"{_vec(problem.robot.leg_min)} .. {_vec(problem.robot.leg_max)}"),
        ("v_max (mm/s)", _vec(problem.v_max)),
        ("a_max (mm/s^2)", _vec(problem.a_max)),
        ("detour max offset (mm)", f"{problem.detour.max_offset:g}"),
        ("control rate (Hz)", f"{problem.timing.rate_hz:g}"),
        ("objective", _e(problem.objective)),
    ]
    rows += _joint_problem_rows(problem)
    return rows


#: the rows of a problem that a task gives per waypoint or per segment instead
_PER_SEGMENT = ("name", "source", "start (mm, rad)", "goal (mm, rad)")


def _task_html(task: Any) -> str:
    """A task's problem: its name, its source, its waypoints (pose, stop or pass-through,
    dwell) and its segments' shared settings (those of its first segment: the segments share
    the robot, the margins and the limits)."""
    rows = [("name", _e(task.name)), ("source", _e(task.source))]
    rows += [
        ("segments", _e(len(task.segments))),
        *((k, v) for k, v in _problem_rows(task.segments[0]) if k not in _PER_SEGMENT),
    ]
    body = "".join(f"<tr><th>{k}</th><td>{v}</td></tr>" for k, v in rows)
    points = "".join(
        f"<tr><td>{i}</td><td>{_vec(w.pose)}</td><td>{'stop' if w.stop else 'pass through'}"
        f"</td><td>{_num(w.dwell) if w.stop else ''}</td></tr>"
        for i, w in enumerate(task.waypoints)
    )
    return (
        f'<table id="problem">{body}</table><h3>Waypoints</h3><table id="waypoints">'
        "<thead><tr><th>waypoint</th><th>pose (mm, rad)</th><th>kind</th><th>dwell (s)</th>"
        f"</tr></thead><tbody>{points}</tbody></table>"
    )


def _segments_html(method: str, s: dict, task: Any) -> list[str]:
    """A task method's segments, one row each: status, duration (s) and reason."""
    parts = s.get("segments")
    if not parts or task is None:
        return []
    rows = "".join(
        f"<tr class='{'ok' if p.get('certified') else 'bad'}'><td>{_e(task.segment_label(k))}"
        f"</td><td>{_e(p.get('status'))}</td><td>{_num(p.get('duration_s'))}</td>"
        f"<td>{_e(p.get('reason') or p.get('timing') or '')}</td></tr>"
        for k, p in enumerate(parts)
    )
    return [
        f"<li>segments:<table id='segments-{_e(method)}'><thead><tr><th>segment</th>"
        "<th>status</th><th>duration (s)</th><th>reason or timing</th></tr></thead>"
        f"<tbody>{rows}</tbody></table></li>"
    ]


def _joint_problem_rows(problem: Problem) -> list[tuple[str, str]]:
    """The joint limits (deg) and the leg diameter and clearance margin (mm), where given."""
    rows = []
    if problem.joint_limits is not None:
        rows.append(("joint angle limits (deg)", _vec(np.rad2deg(problem.joint_limits))))
    if problem.robot.leg_diameter is not None:
        rows.append(("leg diameter (mm)", f"{problem.robot.leg_diameter:g}"))
        rows.append(("clearance margin (mm)", f"{problem.margins.clearance:g}"))
    return rows


def _joint_line(j: dict) -> str:
    """``hexapod platform 1 (joint 7) at u = 0.990: 29.49 deg against its limit of 40.00
    deg, 10.51 deg within it``."""
    side = "over" if j["reserve_deg"] < 0 else "within"
    return (
        f"{_e(j['joint'])} (joint {_e(j['index'])}) at u = {_num(j['u'], 3)}: "
        f"{_num(j['angle_deg'], 2)} deg against its limit of {_num(j['limit_deg'], 2)} deg, "
        f"{_num(abs(j['reserve_deg']), 2)} deg {side} it"
    )


def _joint_html(method: str, s: dict) -> list[str]:
    """The joint of the largest angle and, where another joint is nearer its own limit, that
    limiting joint; the limiting pair (the smallest clearance, where in u): a method's dense
    check, where given; red when over the limit."""
    lines = []
    top, low = s.get("max_joint_angle_at"), s.get("limiting_joint")
    if top and low:
        cls = "bad" if low["reserve_deg"] < 0 else "ok"
        text = f"largest joint angle: {_joint_line(top)}"
        if (low["index"], low["u"]) != (top["index"], top["u"]):
            text += f"; nearest its limit: {_joint_line(low)}"
        lines.append(f"<li id='limiting-joint-{_e(method)}' class='{cls}'>{text}</li>")
    p = s.get("limiting_pair")
    if p:
        over = p["reserve"] < 0
        side = "short of" if over else "above"
        lines.append(
            f"<li id='limiting-pair-{_e(method)}' class='{'bad' if over else 'ok'}'>"
            f"closest legs: {_e(p['pair'])} at u = {_num(p['u'], 3)}: clearance "
            f"{_num(p['clearance'], 3)} mm (axis distance less the leg diameter), "
            f"{_num(abs(p['reserve']), 3)} mm {side} the margin of {_num(p['margin'], 3)} mm</li>"
        )
    return lines


def _files_html(method: str, s: dict, certified: bool) -> list[str]:
    """Links to the method's path and profile files (``path_file``, ``profile_file``), the
    path of a method that is not certified marked as no plan."""
    if not s.get("path_file"):
        return []
    link = f'<a href="{_e(s["path_file"])}">{_e(s["path_file"])}</a>'
    if certified:
        text = f"path: {link}"
    else:
        text = f"path (not certified, not a plan: do not run it): {link}"
    if s.get("profile_file"):
        text += f'; profile: <a href="{_e(s["profile_file"])}">{_e(s["profile_file"])}</a>'
    cls = "" if certified else " class='bad'"
    return [f"<li id='files-{_e(method)}'{cls}>{text}</li>"]


def _violation_text(v: Any) -> str:
    """A summary's violation (``{measure, leg, u_from, u_to, u_worst, value, limit}``, joint
    or pair names beside) in words: :meth:`hybrid_opt.certify.Violation.describe`."""
    from hybrid_opt.certify import Violation

    try:
        keys = ("measure", "leg", "u_from", "u_to", "u_worst", "value", "limit")
        return Violation(**{k: v[k] for k in keys}).describe()
    except (KeyError, TypeError, ValueError, IndexError):  # not a violation's record
        return str(v)


def _offset_line(s: dict, max_offset: float | None) -> list[str]:
    """The largest offset from the nominal path (mm) and its limit, ``detour.max_offset``."""
    if s.get("max_offset") is None:
        return []
    limit = "" if max_offset is None else f" (limit {max_offset:g} mm)"
    return [f"<li>largest offset from the nominal path {_num(s['max_offset'], 3)} mm{limit}</li>"]


def _method_html(method: str, s: dict, max_offset: float | None = None, task: Any = None) -> str:
    cert = s.get("certificate") or {}
    lb = cert.get("min_lower_bound") or {}
    ok = bool(s.get("certified"))
    lines = [
        f'<h3 id="method-{_e(method)}" class="{"ok" if ok else "bad"}">{_e(method)}: '
        f"{'certified' if ok else 'NOT certified'} ({_e(s.get('status'))})</h3><ul>"
    ]
    if s.get("reason"):
        lines.append(f"<li>reason: <span class='reason'>{_e(s['reason'])}</span></li>")
    if cert:
        proven = cert.get("proven")
        lines.append(
            f"<li>proof ({_e(cert.get('method'))}): "
            f"{'proven for every u' if proven else 'not proven'}, "
            f"{_e(cert.get('intervals'))} intervals, {_e(cert.get('bisections'))} bisections"
            f"{', ' + _num(cert.get('time_s'), 3) + ' s' if cert.get('time_s') is not None else ''}"
            "</li>"
        )
        if lb:
            parts = ", ".join(
                f"{_e(k)}{' reserve' if k == 'offset' else ''} {_num(v, 4)}"
                f"{_BOUND_UNITS.get(k, '')}"
                for k, v in lb.items()
            )
            lines.append(
                f"<li>smallest proven margins (limit subtracted, >= 0 is safe): {parts}</li>"
            )
        for u in cert.get("unproven") or []:
            lines.append(f"<li class='bad'>unproven: {_e(u)}</li>")
    for v in (s.get("violations") or [])[:5]:
        lines.append(f"<li class='bad'>violation: {_e(_violation_text(v))}</li>")
    worst = s.get("worst") or {}
    if worst:
        lines.append(
            f"<li>closest approach: {_e(worst.get('measure'))}"
            f"{' leg ' + _e(worst['leg']) if worst.get('leg') else ''} at u = "
            f"{_num(worst.get('u'), 3)}</li>"
        )
    lines += _offset_line(s, max_offset)
    lines += _joint_html(method, s)
    lines.append(f"<li>split factor: {_e(s.get('delta_mode', 'scalar'))}</li>")
    lines += _files_html(method, s, ok)
    lines += _segments_html(method, s, task)
    if s.get("timing"):
        lines.append(f"<li>timing: {_e(s['timing'])}</li>")
    if s.get("duration_s") is not None:
        lines.append(
            f"<li>profile: {_num(s['duration_s'])} s, largest |v|/v_max "
            f"{_num(s.get('max_speed_ratio'), 4)}, |a|/a_max {_num(s.get('max_accel_ratio'), 4)}, "
            f"time stretch {_num(s.get('time_stretch'), 4)}, forward-kinematics replay error "
            f"{_num(s.get('replay_position_error_mm'), 9)} mm</li>"
        )
    lines.append("</ul>")
    return "".join(lines)


def _figures_html(directory: Path) -> str:
    names = [n for n in FIGURES if (directory / n).is_file()]
    names += sorted(
        p.name for p in directory.glob("*.png") if p.name not in FIGURES and p.is_file()
    )
    if not names:
        return "<p>No figures were written (<code>--no-plots</code>, or none could be drawn).</p>"
    out = []
    for name in names:
        data = base64.b64encode((directory / name).read_bytes()).decode("ascii")
        cap = FIGURES.get(name, name)
        out.append(
            f'<figure><img alt="{_e(name)}" src="data:image/png;base64,{data}">'
            f"<figcaption>{_e(name)}: {_e(cap)}</figcaption></figure>"
        )
    return "".join(out)


def report_html(
    directory: str | Path,
    problem: Problem,
    summaries: dict[str, dict],
    *,
    animation: str | None,
    problems: list[str] = (),
    task: Any = None,
) -> str:
    """The page's HTML.

    Parameters
    ----------
    directory : path
        The run's folder (its PNG figures are embedded).
    problem : Problem
    summaries : dict
        ``summary.json``'s ``results``.
    animation : str or None
        The animation's file name (linked), or None when there is none.
    problems : list of str
        Views that could not be drawn, one line each.
    task : Task, optional
        The run's task (:class:`hybrid_opt.problem.Task`): its waypoints and each method's
        segments are shown, and the page is named after it; ``problem`` is its first segment.
    """
    directory = Path(directory)
    safe, verdict = _verdict(summaries)
    table = _table_html(summaries)
    anim = (
        f'<p><a id="animation-link" href="{_e(animation)}">Open the 3D animation</a> '
        "(the robot along each timed path, legs coloured by stroke margin).</p>"
        if animation
        else "<p>No animation: it could not be drawn (below).</p>"
        if any(p.startswith(ANIMATION_FILE) for p in problems)
        else "<p>No animation: no method has a timed path.</p>"
    )
    issues = ""
    if problems:
        items = "".join(f"<li>{_e(p)}</li>" for p in problems)
        issues = f'<h2>Views not drawn</h2><ul id="view-problems">{items}</ul>'
    max_offset = problem.detour.max_offset
    methods = "".join(_method_html(m, s, max_offset, task) for m, s in summaries.items())
    return _PAGE.format(
        name=_e(problem.name if task is None else task.name),
        verdict_class="safe" if safe else "unsafe",
        verdict=_e(verdict),
        problem=_problem_html(problem) if task is None else _task_html(task),
        table=table,
        animation=anim,
        methods=methods,
        figures=_figures_html(directory),
        issues=issues,
    )


def write_report(
    directory: str | Path,
    problem: Problem,
    summaries: dict[str, dict],
    *,
    animation: str | None,
    problems: list[str] = (),
    task: Any = None,
) -> Path:
    """Write ``report.html`` into ``directory`` (see :func:`report_html`); returns its path."""
    target = Path(directory) / REPORT_FILE
    text = report_html(
        directory, problem, summaries, animation=animation, problems=problems, task=task
    )
    write_atomic(target, text)
    return target


_PAGE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>{name}: plan report</title>
<style>
 body {{ font-family: sans-serif; margin: 1em 2em; max-width: 80em; }}
 table {{ border-collapse: collapse; margin: 0.5em 0; }}
 th, td {{ border: 1px solid #ccc; padding: 0.2em 0.6em; text-align: right; }}
 #problem th, #problem td {{ text-align: left; }}
 thead th {{ background: #eee; }}
 .ok {{ color: #1a7f37; }}
 .bad {{ color: #c00000; }}
 td.ok {{ background: #e6f4ea; font-weight: bold; }}
 td.bad {{ background: #fde8e8; font-weight: bold; }}
 #verdict {{ padding: 0.7em 1em; border-radius: 4px; font-size: 1.1em; }}
 #verdict.safe {{ background: #e6f4ea; border: 2px solid #1a7f37; }}
 #verdict.unsafe {{ background: #fde8e8; border: 2px solid #c00000; }}
 figure {{ margin: 1em 0; }}
 img {{ max-width: 100%; }}
 .scope {{ color: #555; font-size: 0.9em; }}
</style>
</head>
<body>
<h1>{name}: plan report</h1>
<p id="verdict" class="{verdict_class}">{verdict}</p>
<p class="scope">"Certified" is a proof over every u in [0, 1] of the model of
docs/model.md (in the hybrid_opt repository) along the planned curve: every leg within its
stroke limits less the stroke margin, both singularity ratios above their margins. The
controller's tracking is not proven; the time profile is checked against v_max and a_max at
every control period and on a dense grid.</p>
{animation}
<h2>Problem</h2>
{problem}
<h2>Methods compared</h2>
{table}
<h2>Certificates and reasons</h2>
{methods}
{issues}
<h2>Figures</h2>
{figures}
</body>
</html>
"""
