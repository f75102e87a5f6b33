"""``animation.html``: the robot in 3D along the timed path of each certified method.

One self-contained file that works offline: plotly.js is embedded (the text of plotly's
``include_plotlyjs=True``, :func:`plotly.offline.get_plotlyjs`), the frames are embedded
as JSON, and a small script of ours draws them with ``Plotly.restyle``: play/pause, a time
slider in seconds, a method switch and a playback speed. Drawn: the base, platforms A and E
as filled polygons, the passive column, the nine legs (one trace for the six hexapod legs,
one for the three tripod legs) coloured by their stroke margin (red at or within the
problem's stroke margin), the end-effector trace so far, the whole timed path and the
nominal path. Where the problem has force limits and the profiles carry the legs' forces,
the legs are coloured by ``|f| / f_max`` instead (red at or over the cap ``1 -
margins.force``), with a switch back to the stroke margin, and the readout gives the frame's
largest ``|f|``. Where the robot has a leg diameter, the legs are also drawn as cylinders of
that diameter about their axes (a mesh coloured as the legs are), the closest two legs of
each frame are joined by a red segment between their axes' closest points, and the readout
gives that pair and its clearance (axis distance less the diameter, mm).
"""

from __future__ import annotations

import html
import json
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hybrid_opt._runtime.atomic import write_atomic
from hybrid_opt.kinematics import PAIRS
from hybrid_opt.outputs._animation_page import (
    COLOURING_CONTROL,
    CYLINDER_LEGEND,
    FORCE_LEGEND,
    FORCE_PAGE_SCRIPT,
    PAGE_SCRIPT,
    PAGE_SOURCE,
    PAGE_TEMPLATE,
    STROKE_LEGEND,
    script_variant,
)
from hybrid_opt.outputs._scene import (
    CYLINDER_SIDES,
    DEFAULT_FPS,
    Landmarks,
    MethodFrames,
    Scene,
    cylinder_faces,
    cylinder_mesh,
    leg_axes,
    problem_landmarks,
    run_scene,
)

if TYPE_CHECKING:
    from hybrid_opt.problem import Problem
    from hybrid_opt.results import RunResult

__all__ = [
    "ANIMATION_FILE",
    "AnimationError",
    "colour_scale",
    "figure_dict",
    "force_colour_scale",
    "has_cylinders",
    "has_forces",
    "plotly_js",
    "stop_times",
    "write_animation",
]

ANIMATION_FILE = "animation.html"
#: width of the colour ramp above the required stroke margin, mm (greener beyond it)
COLOUR_SPAN_MM = 20.0
#: trace indices of the figure (the script restyles them by these)
TRACES = {
    "base": 0,
    "nominal": 1,
    "plan": 2,
    "done": 3,
    "a": 4,
    "e": 5,
    "column": 6,
    "hex": 7,
    "tri": 8,
    "tool": 9,
    "ends": 10,
}
#: the traces after :data:`TRACES` where the robot has a leg diameter
CYLINDER_TRACES = {"cylinders": 11, "closest": 12}
METHOD_COLOURS = {
    "greedy": "#e08214",
    "optimal": "#2166ac",
    "optimal_fast": "#1b7837",
    "nominal": "#777777",
}


class AnimationError(Exception):
    """The animation cannot be drawn (no timed method, or plotly is missing)."""


def plotly_js() -> str:
    """The minified plotly.js bundled with plotly (what ``include_plotlyjs=True`` embeds).

    Raises
    ------
    AnimationError
        plotly is not installed.
    """
    try:
        from plotly.offline import get_plotlyjs
    except ImportError as exc:
        raise AnimationError(f"plotly is not installed ({exc}); pip install plotly") from None
    return get_plotlyjs()


def colour_scale(required_mm: float, span_mm: float = COLOUR_SPAN_MM) -> dict:
    """The legs' colour mapping: red at or below ``required_mm`` (the problem's stroke
    margin), then orange, yellow and green at ``required_mm + span_mm`` and beyond.

    Returns
    -------
    dict
        ``cmin``, ``cmax`` (mm) and ``colorscale`` (plotly's [[fraction, colour], ...]).
    """
    below = span_mm / 20.0
    cmin, cmax = required_mm - below, required_mm + span_mm
    f0 = below / (cmax - cmin)
    return {
        "cmin": cmin,
        "cmax": cmax,
        "colorscale": [
            [0.0, "#c00000"],
            [f0, "#c00000"],
            [f0 + 1e-4, "#f46d43"],
            [0.3, "#fdae61"],
            [0.6, "#d9ef8b"],
            [1.0, "#1a9850"],
        ],
    }


def force_colour_scale(cap: float) -> dict:
    """The legs' colour mapping by force: ``|f| / f_max`` from green at 0 through yellow
    and orange to red at ``cap`` (the fraction of f_max the problem allows, ``1 -
    margins.force``) and beyond.

    Returns
    -------
    dict
        ``cmin`` = 0, ``cmax`` = 1 (of f_max) and ``colorscale`` (plotly's [[fraction,
        colour], ...]); a ratio over 1 is drawn in the colour of 1.
    """
    f0 = float(np.clip(cap, 1e-3, 1.0))
    scale = [
        [0.0, "#1a9850"],
        [0.4 * f0, "#d9ef8b"],
        [0.7 * f0, "#fdae61"],
        [f0 - 1e-4, "#f46d43"],
        [f0, "#c00000"],
    ]
    if f0 < 1.0:
        scale.append([1.0, "#c00000"])
    return {"cmin": 0.0, "cmax": 1.0, "colorscale": scale}


def has_forces(problem: Problem, frames: dict[str, MethodFrames]) -> bool:
    """Whether the page colours the legs by force: the problem has force limits and some
    method's frames carry forces."""
    return problem.force_limits is not None and any(f.forces is not None for f in frames.values())


def has_cylinders(problem: Problem) -> bool:
    """Whether the page draws the legs as cylinders: the robot has a leg diameter."""
    return problem.robot.leg_diameter is not None


def _cylinder_traces(problem: Problem, first: MethodFrames, scale: dict) -> list[dict]:
    """The legs' cylinders (one mesh, coloured by ``intensity`` on the legs' scale) and the
    segment that joins the closest two legs, both at the first frame."""
    starts, ends = leg_axes(first.points)
    vertices = cylinder_mesh(starts[0], ends[0], problem.robot.leg_diameter)
    faces = cylinder_faces(9)
    closest = first.closest[0]
    return [
        {
            "type": "mesh3d",
            "name": f"legs (diameter {problem.robot.leg_diameter:g} mm)",
            "showlegend": True,
            "i": faces[:, 0].tolist(),
            "j": faces[:, 1].tolist(),
            "k": faces[:, 2].tolist(),
            "intensity": [0.0] * len(vertices),
            "intensitymode": "vertex",
            "cmin": scale["cmin"],
            "cmax": scale["cmax"],
            "colorscale": scale["colorscale"],
            "showscale": False,
            "opacity": 0.55,
            "hoverinfo": "skip",
            **_xyz(vertices),
        },
        {
            "type": "scatter3d",
            "mode": "lines+markers",
            "name": "closest legs",
            "line": {"color": "#c00000", "width": 5},
            "marker": {"size": 3, "color": "#c00000"},
            "hoverinfo": "text",
            "text": ["", ""],
            **_xyz(closest),
        },
    ]


def _clearance_data(f: MethodFrames) -> dict:
    """A method's closest pair at its frames: ``clearance`` (F,), mm (axis distance less the
    diameter), ``pair`` (F,), 1..18 of PAIRS, and ``closest`` (F, 6), the two closest points
    of their axes, mm."""
    return {
        "clearance": np.round(np.min(f.clearances, axis=1), 3).tolist(),
        "pair": (np.argmin(f.clearances, axis=1) + 1).tolist(),
        "closest": np.round(f.closest.reshape(len(f.t), 6), 2).tolist(),
    }


def _stroke_colorbar(problem: Problem, scale: dict) -> dict:
    return {
        "title": {"text": "leg stroke<br>margin (mm)"},
        "tickvals": [scale["cmin"] + COLOUR_SPAN_MM / 20, scale["cmax"]],
        "ticktext": [f"{problem.margins.stroke:g} (limit)", f">= {scale['cmax']:g}"],
        "len": 0.6,
    }


def _newtons(values: np.ndarray) -> str:
    """``"139.5 N"`` when every leg has the same figure, else the range."""
    lo, hi = float(np.min(values)), float(np.max(values))
    return f"{lo:g} N" if np.isclose(lo, hi) else f"{lo:g}-{hi:g} N"


def _force_colorbar(problem: Problem) -> dict:
    cap = 1.0 - float(problem.margins.force)
    f_max = _newtons(np.asarray(problem.robot.f_max, dtype=float))
    caps = _newtons(np.asarray(problem.force_limits, dtype=float))
    if cap >= 1.0:
        ticks, text = [0.0, 1.0], ["0 N", f"1 = f_max = cap ({f_max})"]
    else:
        ticks = [0.0, cap, 1.0]
        text = ["0 N", f"{cap:g} = cap ({caps})", f"1 = f_max ({f_max})"]
    return {
        "title": {"text": "leg force<br>|f| / f_max"},
        "tickvals": ticks,
        "ticktext": text,
        "len": 0.6,
    }


def _colourings(problem: Problem) -> dict:
    """Both colourings of the legs, for the page's switch: ``cmin``, ``cmax``,
    ``colorscale`` and the hexapod trace's ``colorbar`` of each."""
    stroke = colour_scale(float(problem.margins.stroke))
    force = force_colour_scale(1.0 - float(problem.margins.force))
    return {
        "stroke": {**stroke, "colorbar": _stroke_colorbar(problem, stroke)},
        "force": {**force, "colorbar": _force_colorbar(problem)},
    }


def _closed(points: np.ndarray) -> np.ndarray:
    return np.vstack([points, points[:1]])


def _xyz(points: np.ndarray, nd: int = 2) -> dict:
    p = np.round(np.asarray(points, dtype=float), nd)
    return {"x": p[:, 0].tolist(), "y": p[:, 1].tolist(), "z": p[:, 2].tolist()}


def _line(name: str, points: np.ndarray, colour: str, width: float, **extra) -> dict:
    trace = {
        "type": "scatter3d",
        "mode": "lines",
        "name": name,
        "line": {"color": colour, "width": width},
        "hoverinfo": "name",
        **_xyz(points),
    }
    trace.update(extra)
    return trace


def figure_dict(
    problem: Problem, frames: dict[str, MethodFrames], landmarks: Landmarks | None = None
) -> dict:
    """The plotly figure (``data``, ``layout``) at the first frame of the first method.

    ``landmarks`` (:class:`~hybrid_opt.outputs._scene.Landmarks`) gives the nominal path and
    the marked points; by default the problem's own (its start and goal).

    Every trace is a ``scatter3d`` (WebGL); the moving ones are replaced frame by frame by
    the page's script. Axes are fixed to the extent of every frame so the view holds still.
    The legs start on the force colouring where the page has forces (:func:`has_forces`),
    else on the stroke margin's.
    """
    first = next(iter(frames.values()))
    pts = first.points
    scale = _colourings(problem)["force" if has_forces(problem, frames) else "stroke"]
    colorbar = scale.pop("colorbar")
    marks = landmarks if landmarks is not None else problem_landmarks(problem)
    nominal = marks.nominal
    everything = np.vstack(
        [pts.base, nominal]
        + [
            np.vstack([f.points.top.reshape(-1, 3), f.points.upper.reshape(-1, 3), f.trace])
            for f in frames.values()
        ]
    )
    lo, hi = everything.min(axis=0), everything.max(axis=0)
    pad = 0.08 * float(np.max(hi - lo))
    lo, hi = lo - pad, hi + pad
    ext = hi - lo
    ratio = ext / float(np.max(ext))
    colour = METHOD_COLOURS.get(first.method, "#762a83")
    data = [
        _line(
            "base",
            _closed(pts.base),
            "#555555",
            4,
            surfaceaxis=2,
            surfacecolor="#bbbbbb",
            opacity=0.9,
        ),
        _line(
            "nominal path",
            nominal,
            "#888888",
            3,
            line={"color": "#888888", "width": 3, "dash": "dash"},
        ),
        _line("timed path", first.trace, colour, 2, opacity=0.5),
        _line("end-effector trace", first.points.tool[:1], colour, 6),
        _line(
            "platform A",
            _closed(pts.top[0]),
            "#3a5f8f",
            4,
            surfaceaxis=2,
            surfacecolor="#9ecae1",
            opacity=0.8,
        ),
        _line(
            "platform E",
            _closed(pts.upper[0]),
            "#54278f",
            4,
            surfaceaxis=2,
            surfacecolor="#bcbddc",
            opacity=0.8,
        ),
        _line(
            "column",
            np.vstack([pts.centre_a[:1], pts.centre_e[:1]]),
            "#444444",
            3,
        ),
        {
            "type": "scatter3d",
            "mode": "lines",
            "name": "hexapod legs 1-6",
            "showlegend": False,
            "line": {
                "width": 9,
                "color": [0.0] * 18,
                "showscale": True,
                "colorbar": colorbar,
                **scale,
            },
            "hoverinfo": "text",
            "x": [0.0] * 18,
            "y": [0.0] * 18,
            "z": [0.0] * 18,
        },
        {
            "type": "scatter3d",
            "mode": "lines",
            "name": "tripod legs 7-9",
            "showlegend": False,
            "line": {"width": 9, "color": [0.0] * 9, "showscale": False, **scale},
            "hoverinfo": "text",
            "x": [0.0] * 9,
            "y": [0.0] * 9,
            "z": [0.0] * 9,
        },
        {
            "type": "scatter3d",
            "mode": "markers",
            "name": "end-effector",
            "marker": {"size": 5, "color": "#000000"},
            "hoverinfo": "name",
            **_xyz(pts.tool[:1]),
        },
        {
            "type": "scatter3d",
            "mode": "markers+text",
            "name": marks.name,
            "marker": {"size": 4, "color": "#444444", "symbol": "diamond"},
            "text": list(marks.labels),
            "textposition": "top center",
            "hoverinfo": "text",
            **_xyz(marks.points),
        },
    ]
    if has_cylinders(problem):
        data += _cylinder_traces(problem, first, scale)
    axis = {"showbackground": True, "backgroundcolor": "#f4f4f4"}
    layout = {
        "margin": {"l": 0, "r": 0, "t": 10, "b": 0},
        "showlegend": True,
        "legend": {"x": 0.0, "y": 1.0},
        "uirevision": "keep",
        "scene": {
            "xaxis": {**axis, "title": {"text": "x (mm)"}, "range": [lo[0], hi[0]]},
            "yaxis": {**axis, "title": {"text": "y (mm)"}, "range": [lo[1], hi[1]]},
            "zaxis": {**axis, "title": {"text": "z (mm)"}, "range": [lo[2], hi[2]]},
            "aspectmode": "manual",
            "aspectratio": {"x": ratio[0], "y": ratio[1], "z": ratio[2]},
            "camera": {"eye": {"x": 1.5, "y": -1.5, "z": 0.9}},
        },
    }
    return {"data": data, "layout": layout}


def _force_data(f: MethodFrames, f_max: np.ndarray) -> dict:
    """A method's forces at its frames: ``forces`` (F, 9), N, compression positive, and
    ``force_ratio`` (F, 9), ``|f| / f_max``; empty when the frames have no forces."""
    if f.forces is None:
        return {}
    return {
        "forces": np.round(f.forces, 2).tolist(),
        "force_ratio": np.round(np.abs(f.forces) / f_max, 4).tolist(),
    }


def _method_data(f: MethodFrames) -> dict:
    p = f.points
    flat = np.concatenate(
        [
            p.top.reshape(len(f.t), -1),
            p.lower.reshape(len(f.t), -1),
            p.upper.reshape(len(f.t), -1),
            p.centre_a,
            p.centre_e,
            p.tool,
        ],
        axis=1,
    )
    return {
        "duration": round(float(f.t[-1]), 4),
        "t": np.round(f.t, 4).tolist(),
        "u": np.round(f.u, 4).tolist(),
        "pts": np.round(flat, 2).tolist(),
        "legs": np.round(p.legs, 2).tolist(),
        "margins": np.round(f.margins, 3).tolist(),
        "trace": _xyz(f.trace, 1),
        "colour": METHOD_COLOURS.get(f.method, "#762a83"),
    }


def page_html(
    problem: Problem,
    frames: dict[str, MethodFrames],
    skipped: dict[str, str],
    landmarks: Landmarks | None = None,
) -> str:
    """The whole page: plotly.js, the figure, the frames and the controls. A task's
    ``landmarks`` mark its waypoints in the scene and its stops on the time slider."""
    fig = figure_dict(problem, frames, landmarks)
    forces = has_forces(problem, frames)
    methods = {m: _method_data(f) for m, f in frames.items()}
    stops = {} if landmarks is None else landmarks.stops
    for m in methods:
        if stops.get(m):
            methods[m]["stops"] = [[round(float(a), 4), round(float(b), 4)] for a, b in stops[m]]
    if forces:
        f_max = np.asarray(problem.robot.f_max, dtype=float)
        for m, f in frames.items():
            methods[m].update(_force_data(f, f_max))
    payload = {
        "problem": problem.name,
        "stroke_required": float(problem.margins.stroke),
        "order": list(frames),
        "methods": methods,
        "traces": TRACES,
        "figure": fig,
        "config": {"displaylogo": False, "responsive": True, "showSendToCloud": False},
    }
    if forces:
        payload["force"] = {
            "f_max": f_max.tolist(),
            "caps": np.asarray(problem.force_limits, dtype=float).tolist(),
            "cap_ratio": 1.0 - float(problem.margins.force),
        }
        payload["colouring"] = _colourings(problem)
    cylinders = has_cylinders(problem)
    if cylinders:
        for m, f in frames.items():
            methods[m].update(_clearance_data(f))
        payload["traces"] = {**TRACES, **CYLINDER_TRACES}
        payload["cylinders"] = {
            "diameter": float(problem.robot.leg_diameter),
            "sides": CYLINDER_SIDES,
            "margin": float(problem.margins.clearance),
            "pairs": [list(p) for p in PAIRS],
        }
    blob = json.dumps(payload, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")
    options = "".join(
        f'<option value="{html.escape(m)}">{html.escape(m)} ({f.duration_s:.2f} s)</option>'
        for m, f in frames.items()
    )
    notes = "".join(
        f"<li>{html.escape(m)}: not animated, {html.escape(why)}</li>" for m, why in skipped.items()
    )
    notes += "".join(
        f"<li>{html.escape(m)}: {html.escape(stop_times(stops[m]))}</li>"
        for m in frames
        if stops.get(m)
    )
    name = html.escape(problem.name)
    stroke = f"{problem.margins.stroke:g}"
    if forces:
        cap = 1.0 - float(problem.margins.force)
        legend = FORCE_LEGEND.format(
            stroke=stroke, cap=f"{cap:g}", cap_n=_newtons(np.asarray(problem.force_limits))
        )
    else:
        legend = STROKE_LEGEND.format(stroke=stroke)
    script = FORCE_PAGE_SCRIPT if forces else PAGE_SCRIPT
    if cylinders:
        legend += CYLINDER_LEGEND.format(
            diameter=f"{problem.robot.leg_diameter:g}", margin=f"{problem.margins.clearance:g}"
        )
        script = script_variant(PAGE_SOURCE, forces, cylinders=True)
    return PAGE_TEMPLATE.format(
        title=f"{name}: robot animation",
        name=name,
        plotlyjs=plotly_js(),
        options=options,
        colouring=COLOURING_CONTROL if forces else "",
        notes=f"<ul class='notes'>{notes}</ul>" if notes else "",
        data=blob,
        script=script,
        legend=legend,
    )


def stop_times(stops: list[list[float]]) -> str:
    """A task's stops on one method's timeline in words: ``start held to t = 0.50 s; stop 1
    at t = 1.23 - 1.73 s; goal at t = 3.20 s`` (s)."""
    words = []
    last = len(stops) - 1
    for k, (arrive, leave) in enumerate(stops):
        name = "start" if k == 0 else "goal" if k == last else f"stop {k}"
        if k == 0:
            words.append(f"{name} held to t = {leave:.2f} s" if leave > 0 else f"{name} at t = 0")
        elif leave > arrive:
            words.append(f"{name} at t = {arrive:.2f} - {leave:.2f} s")
        else:
            words.append(f"{name} at t = {arrive:.2f} s")
    return "; ".join(words)


def write_animation(
    directory: str | Path, outcome: RunResult | Scene, fps: float = DEFAULT_FPS
) -> tuple[Path, dict[str, str]]:
    """Write ``animation.html`` of every timed method of a run (or a task's
    :class:`~hybrid_opt.outputs._scene.Scene`) into ``directory``.

    Parameters
    ----------
    directory : path
    outcome : RunResult or Scene
    fps : float
        Frames per second drawn from each profile of a run (it is decimated to this rate; a
        scene has its frames already).

    Returns
    -------
    path : Path
    skipped : dict
        method -> why it is not animated.

    Raises
    ------
    AnimationError
        No method has a timed profile, or plotly is missing.
    """
    scene = outcome if isinstance(outcome, Scene) else run_scene(outcome, fps)
    if not scene.frames:
        why = "; ".join(f"{m}: {w}" for m, w in scene.skipped.items()) or "no methods were run"
        raise AnimationError(f"no timed path to animate ({why})")
    target = Path(directory) / ANIMATION_FILE
    page = page_html(scene.problem, scene.frames, scene.skipped, scene.landmarks)
    write_atomic(target, page)
    return target, scene.skipped
