"""One pipeline from a problem to its outputs: plan, certify, time, write.

:func:`run` plans a problem with the requested methods (the :data:`PLANNERS` registry),
times every certified path with TOPP-RA and returns a :class:`RunResult`; :func:`write`
stages its files (summary.json, the CSVs, the figures) and moves them in when all are
there. The command line, the examples and batch runs all go through here.
"""

from __future__ import annotations

import dataclasses
import importlib
import sys
from collections.abc import Callable, Iterable
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING

from hybrid_opt._runtime import forked
from hybrid_opt.errors import TimingError
from hybrid_opt.kinematics import require
from hybrid_opt.outputs import (
    figure_imports,
    is_plan_file,
    joint_figures,
    run_files,
    write_path_csv,
    write_profile_csv,
    write_staged,
    write_summary,
)
from hybrid_opt.paths import PlannedPath
from hybrid_opt.planners import PLANNERS, methods_for, timed_greedy_path
from hybrid_opt.problem import require_problem
from hybrid_opt.results import MethodRun, Metrics, PlanResult, RunResult, TimingOutcome

if TYPE_CHECKING:
    from hybrid_opt.problem import Problem

__all__ = [
    "PLAN_TIMEOUT_S",
    "plan_all",
    "plan_and_time",
    "run",
    "time_result",
    "timing_path",
    "write",
]


def timing_path(problem: Problem, result: PlanResult) -> tuple[PlannedPath | None, str]:
    """The path to time for a planner's result, or None and why not.

    Only certified results are timed. A greedy path (linear between samples) is timed as its
    C2 spline interpolation, refined where it breaks the condition and certified again
    (:func:`~hybrid_opt.planners.timed_greedy_path`).

    Raises
    ------
    InputError
        ``problem`` is not a Problem or ``result`` not a PlanResult.
    """
    require_problem(problem)
    require(result, PlanResult, "result", "a PlanResult (a planner's result)")
    if not result.certified:
        return None, f"not timed: the {result.method} path is not certified"
    path = result.path
    if path.derivatives is None:
        spline = timed_greedy_path(problem, path)
        if not spline.certified:
            return None, (
                "not timed: the spline interpolation of the greedy samples is not "
                f"singularity-free after {spline.rounds} refinement round(s): "
                f"{spline.certificate.reason()}"
            )
        path = spline.path
    return path, ""


def time_result(problem: Problem, result: PlanResult) -> TimingOutcome:
    """Time a result with TOPP-RA (verified), or say why it is not timed."""
    from hybrid_opt.timing import time_optimal_profile  # not needed by check

    path, why = timing_path(problem, result)
    if path is None:
        return TimingOutcome(True, None, why)
    try:
        profile = time_optimal_profile(problem, path)
    except TimingError as exc:
        return TimingOutcome(True, None, f"not timed: {exc}")
    return TimingOutcome(True, profile, "ok", path)


#: planned (and timed) by a forked child of its own (:func:`plan_and_time`): the longest
#: IPOPT solve
SOLO = ("optimal_fast",)
#: a planning child still running after this long (s) is given up (a deadlock: it would
#: otherwise be as slow as this process) and its work done here
PLAN_TIMEOUT_S = 3600.0


def _import_all(modules: Iterable[str]) -> None:
    for name in modules:
        try:
            importlib.import_module(name)
        except ImportError:  # the stage that needs it imports it again and says why
            pass


def _fresh() -> bool:
    """No optimal NLP built in this process yet: forked children lose nothing. (Once one
    is, planning stays here, where :func:`~hybrid_opt.planners._optimal_nlp.get_nlp` has it
    cached: children would build theirs again.)"""
    nlp = sys.modules.get("hybrid_opt.planners._optimal_nlp")
    return nlp is None or not nlp.cached()


def _plan_group(problem: Problem, names: list[str], timing: bool) -> dict[str, MethodRun]:
    out = {}
    for name in names:
        result = PLANNERS[name](problem)
        timed = time_result(problem, result) if timing else TimingOutcome(False)
        out[name] = MethodRun(result, _metrics_of(problem, result), timed)
    return out


def _metrics_of(problem: Problem, result: PlanResult) -> Metrics:
    """A result's metrics (:meth:`~hybrid_opt.results.PlanResult.metrics`) with, where the
    robot has their data, the joint-angle and clearance figures of its dense check
    (:func:`hybrid_opt.outputs.joint_figures`: ``max_joint_angle_deg``, ``limiting_joint``,
    ``min_clearance``, ``limiting_pair``), written into ``summary.json`` after the force
    figures."""
    metrics = result.metrics(problem)
    figures = joint_figures(problem, result.path)
    if not figures:
        return metrics
    return dataclasses.replace(metrics, forces={**metrics.forces, **figures})


def plan_and_time(
    problem: Problem,
    names: list[str],
    *,
    timing: bool = True,
    fork: bool = True,
    meanwhile: Callable[[], object] | None = None,
) -> dict[str, MethodRun]:
    """Each method's result, metrics and (``timing``) timing, in the order of ``names``
    (planned, and each timed as soon as it is planned, in that order here).

    With ``fork`` and two processors (:func:`hybrid_opt._runtime.forked.enabled`), the methods in
    :data:`SOLO` are planned and timed by a forked child each and the others by one more
    while this process runs ``meanwhile()`` (:func:`run`: the figures' imports), as
    :func:`hybrid_opt._runtime.forked.share` decides (not one child alone with nothing to overlap);
    the results come back pickled (a path as the call that built it,
    :func:`hybrid_opt.paths.rebuildable`). A child that fails leaves its methods to this
    process, so an error a planner raises is raised here as without children. Without
    ``fork`` (:func:`run` once an NLP is built in this process, a task's segments) every
    method is planned here, where the NLPs built before are cached: children would build
    theirs again. In a child, ``solve_time_s`` includes what the first planner of a process
    pays (imports, the NLP's build) and the other children beside it.
    """
    if not fork:
        return _plan_group(problem, names, timing)
    rest = [n for n in names if n not in SOLO]
    groups = [rest] if rest else []
    groups += [[n] for n in names if n in SOLO]
    groups.sort(key=lambda g: names.index(g[0]))  # redone here in the order of names
    if forked.enabled():
        _endpoints_once(problem)
    values = forked.share(
        [partial(_plan_group, problem, g, timing) for g in groups],
        shared=_shared(problem),
        meanwhile=meanwhile,
        timeout_s=PLAN_TIMEOUT_S,
    )
    runs = {k: v for part in values for k, v in part.items()}
    return {name: runs[name] for name in names}


def _endpoints_once(problem: Problem) -> None:
    """The endpoint check every planner starts with (cached per problem, 0.15 s of CPU on
    the paper's example), done here before the children fork, so that both inherit it
    instead of each computing it. An error is left to the planners, to raise in order."""
    from hybrid_opt.planners import scalar_verdict

    try:
        scalar_verdict(problem)
    except Exception:  # a warm-up: the planners raise it again, in their order
        pass


def plan_all(
    problem: Problem,
    names: list[str],
    *,
    fork: bool = True,
    meanwhile: Callable[[], object] | None = None,
) -> dict[str, PlanResult]:
    """Each method's result, in the order of ``names``: :func:`plan_and_time` without the
    timing."""
    runs = plan_and_time(problem, names, timing=False, fork=fork, meanwhile=meanwhile)
    return {name: r.result for name, r in runs.items()}


def _shared(problem: Problem) -> dict[str, object]:
    """What a child's values refer to that this process holds: pickled by name."""
    return {"problem": problem, "robot": problem.robot}


def run(
    problem: Problem,
    methods: str | Iterable[str] = "all",
    *,
    timing: bool = True,
    out: str | Path | None = None,
    plots: bool = True,
    children: bool = True,
) -> RunResult:
    """Plan, certify and (``timing``) time a problem with each method; with ``out``, write
    the outputs there too (:func:`write`, ``plots`` for the figures).

    With ``children`` (and two processors, :func:`hybrid_opt._runtime.forked.enabled`) the work is
    shared with forked children (:func:`plan_and_time`, and the figures, see
    :func:`write`); with ``children=False`` it is all done in this process.

    Raises
    ------
    InputError
        ``problem`` is not a Problem.
    UnknownMethodError
        A method not in :data:`PLANNERS`, or an empty list of methods (nothing is written).
    """
    require_problem(problem)
    if not children:
        with forked.disabled():
            return run(problem, methods, timing=timing, out=out, plots=plots)
    names = methods_for(problem, methods)
    drawing = plots and out is not None
    later = [m for m in figure_imports() if m not in sys.modules] if drawing else []
    runs = plan_and_time(
        problem,
        names,
        timing=timing,
        fork=_fresh(),
        meanwhile=partial(_import_all, later) if later else None,
    )
    outcome = RunResult(problem, runs)
    if out is not None:
        write(outcome, out, plots=plots)
    return outcome


def write(
    outcome: RunResult,
    out: str | Path,
    *,
    plots: bool = True,
    wait_s: float = 60.0,
) -> Path:
    """Write a run's files into ``out``: ``summary.json``, each method's path
    (``<method>_path.csv``, or ``<method>_path_uncertified.csv`` when it is not certified),
    ``<method>_profile.csv`` of each timed (so certified) method and (``plots``) the figures
    (two processors: drawn by the command's drawing process, or partly by a forked child,
    :func:`hybrid_opt.outputs.plot_results`, while this process writes the CSV files) and the
    views. ``summary.json`` records the
    file each method's path and profile went to (``path_file``, ``profile_file``) and what
    became of each view (``views``).

    The files are staged on ``out``'s own file system and switched in at once
    (:func:`hybrid_opt.outputs.write_staged`): a failure, an interrupt or a kill at any
    instant leaves the earlier run or this one, whole; another run writing the same folder
    is waited for (``wait_s``). Files of an earlier run that this one does not write stay.

    Raises
    ------
    InputError
        ``out`` exists and is not a directory, cannot be written, or is busy.
    HybridOptError
        A method that is not certified carries a profile (:func:`hybrid_opt.outputs.run_files`):
        nothing is written.
    """
    return write_staged(
        out,
        lambda staging: _write_into(staging, outcome, plots),
        wait_s=wait_s,
        replaces=is_plan_file,  # an earlier run's paths and profiles never outlive it
    )


#: ``summary.json``'s ``views`` of a run written without figures (``plots=False``)
NO_VIEWS = {"animation.html": "skipped: no plots", "report.html": "skipped: no plots"}


def _write_into(directory: Path, outcome: RunResult, plots: bool) -> None:
    problem = outcome.problem
    files = run_files(outcome)  # refuses a profile of a path that is not certified
    written = []

    def tables() -> None:
        """Each method's path CSV and, where timed, its profile CSV."""
        for method, run in outcome.runs.items():
            write_path_csv(directory, problem, run.result.path, certified=run.result.certified)
            if files[method]["profile_file"] is not None:
                write_profile_csv(directory, method, run.timing.profile)
        written.append(True)

    views = dict(NO_VIEWS)
    if plots:
        from hybrid_opt.outputs import plot_results

        # the CSV files are written while other processes draw the figures
        plot_results(directory, problem, outcome.results, outcome.profiles, meanwhile=tables)
    if not written:  # no figures (or a plot_results that did not call it back)
        tables()
    if plots:
        from hybrid_opt.outputs import write_views  # animation.html, report.html (never raises)

        views = write_views(directory, outcome)
    summaries = {m: {**s, **files[m]} for m, s in outcome.summaries().items()}
    write_summary(directory, problem.name, summaries, views=views)
