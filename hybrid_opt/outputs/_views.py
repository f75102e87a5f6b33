"""Views of a finished run: ``animation.html``, ``report.html``, the video and ``view``.

:func:`write_views` is what :func:`hybrid_opt.runs._pipeline.write` calls after the figures (not
with ``plots=False``): it writes the animation (:mod:`~hybrid_opt.outputs._animation`) and the
report (:mod:`~hybrid_opt.outputs._report`) into the run's staging folder and says what became
of each (``summary.json``'s ``views``). A view that cannot exist (the animation of a run with
no timed path) is skipped without a word: its placeholder and the report say so. A view that
fails to draw never loses the run: it is named in the report and on stderr, one line each.
:func:`write_task_views` does the same for a task (every segment on one timeline).
:func:`~hybrid_opt.outputs.write_video` (``solve --video``) and :func:`open_report`
(``hybrid-opt view OUTDIR``) are the other two entry points. plotly, imageio and
imageio-ffmpeg are imported only when a view is drawn.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING

from hybrid_opt._runtime.atomic import write_atomic
from hybrid_opt.errors import InputError
from hybrid_opt.outputs._animation import ANIMATION_FILE, AnimationError, write_animation
from hybrid_opt.outputs._files import run_files
from hybrid_opt.outputs._report import REPORT_FILE, write_report
from hybrid_opt.outputs._scene import DEFAULT_FPS, run_scene

if TYPE_CHECKING:
    from hybrid_opt.results import RunResult

__all__ = [
    "ANIMATION_FILE",
    "REPORT_FILE",
    "open_report",
    "write_task_views",
    "write_views",
]


def _say(line: str) -> None:
    try:
        print(line, file=sys.stderr)
    except (BrokenPipeError, OSError):
        pass


_PLACEHOLDER = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>no animation</title></head>
<body><p>No animation in this run: {why}</p><p><a href="report.html">report</a></p></body></html>
"""


#: the animation's state in ``summary.json``'s ``views`` when no method has a timed path
NO_TIMED_PATH = "skipped: no timed path"


def write_views(
    directory: str | Path, outcome: RunResult, *, fps: float = DEFAULT_FPS
) -> dict[str, str]:
    """Write ``animation.html`` and ``report.html`` of a run into ``directory``.

    Parameters
    ----------
    directory : path
        The run's (staging) folder, holding its figures already.
    outcome : RunResult
    fps : float
        Animation frames per second of profile time (s^-1).

    Returns
    -------
    dict
        Each view's file name -> ``"written"``, ``"skipped: no timed path"`` (the animation
        of a run in which no method is timed: not printed) or ``"not drawn: <error>"`` (a
        view that failed: printed on stderr, one line, and listed in the report). Never
        raises for a view that fails.
    """

    def summaries() -> dict[str, dict]:
        files = run_files(outcome)
        return {m: {**s, **files[m]} for m, s in outcome.summaries().items()}

    return _write(
        Path(directory),
        lambda: run_scene(outcome, fps),
        bool(outcome.profiles),
        summaries,
        outcome.problem,
        None,
    )


def write_task_views(
    directory: str | Path,
    outcome,
    profiles: dict,
    summaries: dict[str, dict],
    *,
    fps: float = DEFAULT_FPS,
) -> dict[str, str]:
    """Write a task's ``animation.html`` (every segment on one timeline, the waypoints marked
    in the scene and the stops on the time slider: :func:`~hybrid_opt.outputs._task_frames.
    task_scene`) and ``report.html`` (its waypoints and each method's segments) into
    ``directory``.

    Parameters
    ----------
    directory : path
        The task's (staging) folder, holding its figures already.
    outcome : TaskRun
    profiles : dict
        method -> the task's profile table as written (None where no profile is written).
    summaries : dict
        ``summary.json``'s ``results``, as written (with ``path_file`` and ``profile_file``).
    fps : float
        Animation frames per second of profile time (s^-1).

    Returns
    -------
    dict
        As :func:`write_views`.
    """
    from hybrid_opt.outputs._task_frames import task_scene

    timed = any(t is not None for t in profiles.values())
    return _write(
        Path(directory),
        lambda: task_scene(outcome, profiles, fps),
        timed,
        lambda: summaries,
        outcome.task.segments[0],
        outcome.task,
    )


def _write(directory: Path, scene, timed: bool, summaries, problem, task) -> dict[str, str]:
    """The animation (from ``scene()``, where ``timed``) and the report (of ``summaries()``)."""
    import html

    views: dict[str, str] = {}
    problems: list[str] = []
    animation = None
    if timed:
        try:
            path, _ = write_animation(directory, scene())
            animation = path.name
            views[ANIMATION_FILE] = "written"
        except Exception as exc:
            kind = "" if isinstance(exc, AnimationError) else f"{type(exc).__name__}: "
            problems.append(f"{ANIMATION_FILE}: {kind}{' '.join(str(exc).split())[:300]}")
            views[ANIMATION_FILE] = f"not drawn: {problems[-1].split(': ', 1)[1]}"
    else:
        views[ANIMATION_FILE] = NO_TIMED_PATH
    if animation is None:
        why = problems[-1] if problems else "no method has a timed path"
        try:  # never leave an earlier run's animation beside this run's report
            write_atomic(directory / ANIMATION_FILE, _PLACEHOLDER.format(why=html.escape(why)))
        except OSError:
            pass
    try:
        write_report(
            directory, problem, summaries(), animation=animation, problems=problems, task=task
        )
        views[REPORT_FILE] = "written"
    except Exception as exc:
        problems.append(f"{REPORT_FILE}: {type(exc).__name__}: {' '.join(str(exc).split())[:300]}")
        views[REPORT_FILE] = f"not drawn: {problems[-1].split(': ', 1)[1]}"
    for line in problems:
        _say(f"hybrid-opt: view not drawn: {line}")
    return views


def open_report(outdir: str | Path, *, browser: bool = True) -> tuple[Path, bool]:
    """Open a finished run's ``report.html`` in the default browser.

    Parameters
    ----------
    outdir : path
        The run's output folder (``solve --out``).
    browser : bool
        False only returns the path.

    Returns
    -------
    path : Path
        The report, absolute.
    opened : bool
        Whether a browser took it (False where there is none, e.g. a headless machine).

    Raises
    ------
    InputError
        ``outdir`` holds no ``report.html``.
    """
    out = Path(outdir)
    report = out / REPORT_FILE
    try:
        found, is_dir = report.is_file(), out.is_dir()
    except OSError as exc:  # a name too long, a symlink loop
        raise InputError(f"view: {str(out)[:200]}: cannot read: {exc.strerror}") from None
    if not found:
        what = "is not a folder" if not is_dir else f"holds no {REPORT_FILE}"
        raise InputError(
            f"view: {str(out)[:200]}: {what} (write one with hybrid-opt solve PROBLEM "
            f"--out {str(out)[:200]}, without --no-plots)"
        )
    report = report.resolve()
    if not browser:
        return report, False
    import webbrowser

    try:
        opened = bool(webbrowser.open(report.as_uri()))
    except (webbrowser.Error, OSError):
        opened = False
    return report, opened
