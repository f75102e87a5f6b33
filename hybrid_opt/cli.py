"""The ``hybrid-opt`` command line: ``check``, ``solve``, ``verify``, ``view``, ``batch``,
``workspace`` and ``bench``.

Exit codes, the same table as README.md's:

=====  ==================================================================================
code   meaning
=====  ==================================================================================
0      done: ``solve``: the decisive method's path is certified and, unless
       ``--no-timing``, timed; ``check``: valid input, not proven infeasible; ``verify``:
       every check holds; ``batch``: every problem ran, certified and timed;
       ``view``, ``workspace``, ``bench``: done
1      internal error (``batch``: some problem had one; its row says which)
2      bad input or usage, one line naming the file and field (``batch``: some file did
       not load; the others ran)
3      not certified: ``solve``: the decisive method has no certified path (infeasible or
       failed; the files are still written); ``check``: proven infeasible (no Delta makes
       an end singularity-free, or a ratio changes sign between them); ``verify``: a check
       fails; ``batch``: some problem has no certified path
4      certified but not timed: ``solve``: timing was asked for and the decisive method's
       certified path has no profile (the terminal and ``summary.json``'s ``timing`` say
       why); ``batch``: some certified problem has no timed path (``results.csv``'s
       ``timing`` column says why)
130    stopped by SIGINT (143 SIGTERM, 129 SIGHUP); the earlier outputs are as they were
141    the reader of stdout went away, quietly
=====  ==================================================================================

``batch`` reports the first of 1, 2, 3, 4 that applies (a problem is certified when any of
its methods is, timed when any of its certified methods is). The decisive method of
``solve`` is the first of :data:`DECISIVE` that ran (``all``: ``optimal``). ``--method`` is one
grammar for ``solve`` and ``batch`` (:func:`parse_methods`). An exception of
:mod:`hybrid_opt.errors` exits with its ``exit_code``.
"""

from __future__ import annotations

import argparse
import atexit
import os
import re
import signal
import sys
import traceback
from pathlib import Path
from typing import TYPE_CHECKING

from hybrid_opt import __version__
from hybrid_opt._runtime.interrupts import deferred, handle_signals, pending
from hybrid_opt.errors import HybridOptError, InputError, Interrupted
from hybrid_opt.outputs import check_out, comparison_table, default_out_dir

if TYPE_CHECKING:
    from hybrid_opt.planners import EndpointReport
    from hybrid_opt.problem import Problem

EXIT_OK, EXIT_INTERNAL, EXIT_INPUT, EXIT_NOT_CERTIFIED, EXIT_NOT_TIMED = 0, 1, 2, 3, 4

#: the method whose result gives ``solve`` its exit code: the first of these that ran
DECISIVE = ("optimal", "optimal_fast", "greedy", "nominal")
#: ``--method``'s help: the names of :data:`hybrid_opt.planners.PLANNERS` and ``all``
METHOD_HELP = (
    "a method: nominal, greedy, optimal, optimal_fast (the optimal planner with objective "
    "fast) or all (every one of them), or a comma list such as greedy,optimal"
)


def parse_methods(text: str) -> tuple[str, ...]:
    """``--method``'s value, for ``solve`` and ``batch``: a method name or a comma list.

    Parameters
    ----------
    text : str
        ``nominal``, ``greedy``, ``optimal``, ``optimal_fast`` (the names of
        :data:`hybrid_opt.planners.PLANNERS`) or ``all``; or several, comma separated
        (spaces around a name are ignored).

    Returns
    -------
    tuple of str
        The names, in order, each once (``all`` is expanded per problem by
        :func:`hybrid_opt.planners.methods_for`).

    Raises
    ------
    UnknownMethodError
        An empty item or a name that is not a method: one line naming it.
    """
    from hybrid_opt.planners import PLANNERS, UnknownMethodError

    names = [name.strip() for name in str(text).split(",")]
    known = ", ".join([*PLANNERS, "all"])
    for name in names:
        if not name:
            raise UnknownMethodError(f"--method: empty name in {text!r} (known: {known})")
        if name != "all" and name not in PLANNERS:
            raise UnknownMethodError(f"--method: unknown method {name!r} (known: {known})")
    return tuple(dict.fromkeys(names))


def _decisive(names) -> str:
    """The method of ``names`` (those that ran) that gives ``solve`` its exit code."""
    names = list(names)
    return next((m for m in DECISIVE if m in names), names[0])


def _fmt(v, nd=3) -> str:
    import numpy as np

    return np.array2string(
        np.asarray(v, dtype=float),
        precision=nd,
        separator=", ",
        suppress_small=True,
        max_line_width=200,
    )


def _report_endpoint(problem: Problem, end: EndpointReport) -> list[str]:
    import numpy as np

    chk = end.at_delta
    margin = chk.stroke_margin[0]
    k = int(margin.argmin())
    lines = [
        f"{end.name} {_fmt(end.pose, 4)} (mm, rad) at delta {_fmt(problem.delta, 3)}:",
        f"  legs (mm): {_fmt(chk.legs[0], 2)}",
        f"  stroke margin (mm): min {margin[k]:.3f} (leg {k + 1}); "
        f"required {problem.margins.stroke:g}",
        f"  det_hex_ratio {chk.det_hex_ratio[0]:.4f} (margin {problem.margins.det_hex_ratio:g}), "
        f"det_tri_ratio {chk.det_tri_ratio[0]:.4f} (margin {problem.margins.det_tri_ratio:g})",
    ]
    if chk.forces is not None:
        size = chk.force_magnitudes()[0]
        j = int(np.argmax(size / chk.force_limits))
        lines.append(
            f"  static leg forces (N, compression > 0): {_fmt(chk.forces[0], 1)}; largest "
            f"|f| {size[j]:.1f} (leg {j + 1}), limit {chk.force_limits[j]:.1f} "
            f"(f_max less margins.force {problem.margins.force:g})"
        )
    if chk.joint_angles is not None:
        from hybrid_opt.certify import joint_label

        share = chk.joint_angles[0] / chk.joint_limits
        j = int(np.argmax(share))
        lines.append(
            f"  largest joint angle: {joint_label(j + 1)} {np.rad2deg(chk.joint_angles[0, j]):.2f} "
            f"deg, limit {np.rad2deg(chk.joint_limits[j]):.4g} deg"
        )
    if chk.clearances is not None:
        from hybrid_opt.certify import pair_label

        j = int(np.argmin(chk.clearances[0]))
        lines.append(
            f"  smallest clearance: {pair_label(j + 1)} {chk.clearances[0, j]:.3f} mm (axis "
            f"distance less the leg diameter), margin {chk.clearance_margin:g} mm"
        )
    if chk.all_ok:
        lines.append("  singularity-free at this delta: yes")
    else:
        why = "; ".join(v.describe(where=False) for v in chk.violations())
        lines.append(f"  singularity-free at this delta: NO ({why})")
    adm = end.admissible
    scope = "scalar Delta" if adm.bounds.shape[0] == 1 else "per-freedom Delta"
    lines.append(f"  {scope} proven singularity-free: {end.intervals()}")
    if not end.feasible:
        lines.append(f"  {adm.reason()}")
    return lines


def _check_task(task) -> int:
    """``check`` of a task: every waypoint (the admissible Delta set proven at each) and
    each segment's nominal path; 3 when a waypoint is proven to break the condition for
    every Delta the planners may use (per freedom too, unless ``delta_per_freedom`` is
    false)."""
    from hybrid_opt.certify import certify_path
    from hybrid_opt.planners import check_endpoint, nominal_path

    first = task.segments[0]
    print(
        f"task {task.name} ({task.source}), robot {first.robot.name}, {len(task.waypoints)} "
        f"waypoints, {len(task.segments)} segments"
    )
    infeasible = []
    for i, w in enumerate(task.waypoints):
        kind = f"stop, dwell {w.dwell:g} s" if w.stop else "pass-through"
        end = check_endpoint(first, f"waypoint {i} ({kind})", w.pose)
        if _proven_out(end) and first.optimal.delta_per_freedom is not False:
            end = check_endpoint(first, end.name, w.pose, per_freedom=True)
        print("\n".join(_report_endpoint(first, end)))
        if _proven_out(end):
            infeasible.append(i)
    for k, seg in enumerate(task.segments):
        cert, _ = certify_path(seg, nominal_path(seg))
        verdict = "singularity-free" if cert.certified else "NOT singularity-free: " + cert.reason()
        print(f"{task.segment_label(k)}, nominal path: {verdict}")
    if infeasible:
        which = ", ".join(map(str, infeasible))
        print(
            f"proven infeasible: waypoint {which} breaks the singularity-free condition for "
            "every Delta"
            if len(infeasible) == 1
            else f"proven infeasible: waypoints {which} break the singularity-free condition "
            "for every Delta"
        )
        return EXIT_NOT_CERTIFIED
    return EXIT_OK


def _proven_out(end) -> bool:
    """An end proven to break the condition for every Delta of its scope (its admissible
    set proven empty, or a ratio proven negative: beyond a singularity)."""
    return end.admissible.proven_empty or any(
        end.sign(m) < 0 for m in ("det_hex_ratio", "det_tri_ratio")
    )


def cmd_check(args) -> int:
    from hybrid_opt.certify import certify_path
    from hybrid_opt.planners import check_endpoints, nominal_path
    from hybrid_opt.problem import load_task

    task = load_task(args.problem)
    if not task.is_single:
        return _check_task(task)
    problem = task.segments[0]
    print(
        f"problem {problem.name} ({problem.source}), robot {problem.robot.name}, "
        f"{problem.samples} samples"
    )
    if problem.force_limits is None and (problem.payload is not None or problem.robot.bodies):
        print(
            "note: a load is given (payload or bodies) but the robot file sets no "
            "actuators.f_max: the actuator forces are not checked"
        )
    # the admissible Delta sets at both ends, proven; per freedom too when the scalar set is
    # empty at an end and the optimal planner may use one (auto), or is told to (true)
    choice = problem.optimal.delta_per_freedom
    feas = check_endpoints(problem, per_freedom=choice is True)
    if choice == "auto" and not (feas.start.feasible and feas.goal.feasible):
        scalar, feas = feas, check_endpoints(problem, per_freedom=True)
        for end in (scalar.start, scalar.goal):
            print("\n".join(_report_endpoint(problem, end)))
        print("per-freedom Delta (the optimal planner's fallback):")
    for end in (feas.start, feas.goal):
        print("\n".join(_report_endpoint(problem, end)))
    path = nominal_path(problem)
    cert, _ = certify_path(problem, path)
    head = (
        f"nominal path (septic, constant delta {_fmt(problem.delta)}, "
        f"{cert.n_checked} dense points, then proven for every u):"
    )
    if cert.certified:
        print(
            f"{head} singularity-free; worst {cert.worst['measure']} at u = {cert.worst['u']:.3f}"
        )
    else:
        print(f"{head} NOT singularity-free:")
        for v in cert.violations:
            print(f"  {v.describe()}")
        if not cert.violations:
            print(f"  {cert.reason()}")
    if feas.proven_infeasible:
        print(f"proven infeasible: {feas.reason}")
        return EXIT_NOT_CERTIFIED
    return EXIT_OK


def cmd_solve(args) -> int:
    from hybrid_opt.outputs import start_drawer, stop_drawer

    if not args.no_plots:  # matplotlib imported on the second processor meanwhile
        start_drawer()
    try:
        return _solve(args)
    finally:
        stop_drawer()  # one the figures did not claim (an error before them)


def _solve(args) -> int:
    from hybrid_opt import runs
    from hybrid_opt.problem import load_task

    methods = parse_methods(args.method)
    task = load_task(args.problem)
    if not task.is_single:
        return _solve_task(args, task, methods)
    problem = task.segments[0]
    if args.objective:
        problem = problem.replace(objective=args.objective)
    out = Path(args.out) if args.out else default_out_dir(problem.name)
    check_out(out)  # before planning: an unwritable --out is told at once
    outcome = runs.run(
        problem, methods, timing=not args.no_timing, out=out, plots=not args.no_plots
    )
    summaries = outcome.summaries()
    print(f"problem {problem.name}: results in {out}")
    print(comparison_table(summaries))
    from hybrid_opt.outputs import reason_lines  # each reason once, with its methods

    for line in reason_lines(summaries):
        print(line)
    if args.video:  # after the run is written: a slow extra that never loses it
        from hybrid_opt.outputs import write_video

        print(write_video(outcome, out)[1])
    decisive = outcome.runs[_decisive(outcome.runs)]
    if not decisive.result.certified:
        return EXIT_NOT_CERTIFIED
    if decisive.timing.attempted and decisive.timing.profile is None:
        return EXIT_NOT_TIMED
    return EXIT_OK


def _solve_task(args, task, methods: tuple[str, ...]) -> int:
    """``solve`` of a task of several segments (or with dwells): one motion, one folder."""
    import dataclasses

    from hybrid_opt.runs import run_task

    if args.objective:
        segs = tuple(s.replace(objective=args.objective) for s in task.segments)
        task = dataclasses.replace(task, segments=segs)
    out = Path(args.out) if args.out else default_out_dir(task.name)
    check_out(out)
    outcome = run_task(task, methods, timing=not args.no_timing, out=out, plots=not args.no_plots)
    summaries = outcome.summaries()
    print(f"task {task.name}: {len(task.segments)} segments, results in {out}")
    print(comparison_table(summaries))
    untimed = {}
    for m, s in summaries.items():
        if not s["certified"]:
            print(f"{m}: {s['status']}: {s['reason']}")
        elif not args.no_timing and s["duration_s"] is None:
            untimed[m] = next(
                f"{task.segment_label(k)}: {p.get('timing')}"
                for k, p in enumerate(s["segments"])
                if p.get("duration_s") is None
            )
            print(f"{m}: {untimed[m]}")
    if args.video:  # after the task is written: a slow extra that never loses it
        from hybrid_opt.runs import write_task_video

        print(write_task_video(outcome, out)[1])
    decisive = _decisive(summaries)
    if not summaries[decisive]["certified"]:
        return EXIT_NOT_CERTIFIED
    return EXIT_NOT_TIMED if decisive in untimed else EXIT_OK


def cmd_verify(args) -> int:
    from hybrid_opt.runs import verify

    report = verify(args.problem, args.file, path_csv=args.path, factor=args.factor)
    print("\n".join(report.lines()))
    return report.exit_code


def cmd_view(args) -> int:
    from hybrid_opt.outputs import open_report

    report, opened = open_report(args.outdir, browser=not args.no_browser)
    print(f"opened {report}" if opened else str(report))
    return EXIT_OK


def cmd_bench(args) -> int:
    try:
        from hybrid_opt_bench import run_bench
    except ImportError:  # the benchmarks are a separate package of the same distribution
        raise InputError(
            "bench: the benchmarks (package hybrid_opt_bench) are not installed"
        ) from None
    return run_bench(args)


def cmd_batch(args) -> int:
    from hybrid_opt._runtime import forked
    from hybrid_opt.runs import run_batch  # imports Dask only when a cluster is used

    methods = parse_methods(args.method)
    check_out(args.out, inside=True)  # results.csv and summary.json go into the folder
    cores = forked.processors()
    if args.workers is not None and cores < args.workers <= 512:  # a local cluster's cap
        _say(f"hybrid-opt: --workers {args.workers}: {cores} used (one per processor)")
    summary = run_batch(
        args.inputs,
        args.out,
        methods=methods,
        timing=not args.no_timing,
        plots=not args.no_plots,
        workers=args.workers,
        scheduler=args.scheduler,
        resume=args.resume,
    )
    print(summary.line())
    return summary.exit_code


def cmd_workspace(args) -> int:
    from hybrid_opt.runs import run_workspace

    check_out(args.out)
    result = run_workspace(
        args.source,
        args.grid,
        args.out,
        orientation=args.orientation,
        delta_mode=args.delta,
        n_deltas=args.deltas,
        workers=args.workers,
        plots=not args.no_plots,
    )
    print(result.line())
    return EXIT_OK


def _add_batch_parsers(sub) -> dict[str, argparse.ArgumentParser]:
    bt = sub.add_parser("batch", help="plan many problems (Dask; results.csv, summary.json)")
    bt.add_argument("inputs", nargs="+", help="problem files, folders of them or glob patterns")
    bt.add_argument("--out", required=True, help="batch folder, DIR/<name>/ per problem (required)")
    bt.add_argument("--method", default="all", help=METHOD_HELP + " (default: %(default)s)")
    who = bt.add_mutually_exclusive_group()
    who.add_argument(
        "--workers",
        type=int,
        help="local worker processes; 0: in this process, without Dask (default: the cores)",
    )
    who.add_argument(
        "--scheduler",
        help="address of a Dask scheduler (default: $DASK_SCHEDULER_ADDRESS when --workers "
        "is not given, else a local cluster)",
    )
    bt.add_argument(
        "--no-timing", action="store_true", help="skip the TOPP-RA profiles (default: timed)"
    )
    bt.add_argument(
        "--no-plots", action="store_true", help="do not write PNG figures (default: written)"
    )
    bt.add_argument(
        "--resume",
        action="store_true",
        help="skip the problems results.csv holds (default: an existing results.csv is refused)",
    )
    bt.set_defaults(func=cmd_batch)
    ws = sub.add_parser("workspace", help="map the singularity-free workspace over a pose grid")
    ws.add_argument("source", help="robot or problem YAML file (margins from a problem)")
    ws.add_argument(
        "--grid",
        nargs="+",
        required=True,
        help="axis=lo:hi:n per axis (x, y, z in mm; alpha, beta, gamma in rad; required)",
    )
    ws.add_argument(
        "--orientation",
        default="0,0,0",
        help="alpha,beta,gamma (rad) of the poses whose axes are not in --grid "
        "(default: %(default)s)",
    )
    ws.add_argument(
        "--delta",
        choices=["scalar", "per-freedom"],
        default="scalar",
        help="the split factor searched at each pose (default: %(default)s)",
    )
    ws.add_argument(
        "--deltas",
        type=int,
        help="Delta grid values (default: 21 for scalar; 6 per freedom for per-freedom)",
    )
    ws.add_argument("--workers", type=int, help="processes; 0: this one (default: the cores)")
    ws.add_argument("--out", required=True, help="output folder (required)")
    ws.add_argument(
        "--no-plots", action="store_true", help="do not write PNG figures (default: written)"
    )
    ws.set_defaults(func=cmd_workspace)
    return {"batch": bt, "workspace": ws}


#: the benchmarks ``bench`` can name (the BENCHMARKS of the benchmarks package), then ``all``
BENCH_CHOICES = (
    "kinematics",
    "certify",
    "optimal",
    "timing",
    "forces",
    "joints",
    "jerk",
    "speed",
    "coldstart",
    "warmsolve",
    "workspacemap",
    "batch",
    "all",
)


def build_parser() -> tuple[argparse.ArgumentParser, dict[str, argparse.ArgumentParser]]:
    """The top-level parser and each command's own parser (for its usage in errors)."""
    p = argparse.ArgumentParser(
        prog="hybrid-opt",
        description="Singularity-free, time-optimal path planning for a hexapod carrying a tripod.",
        epilog="exit codes: 0 done; 1 internal error; 2 bad input; 3 not certified (check: "
        "proven infeasible; verify: FAIL); 4 certified but not timed; 130 interrupted "
        "(README.md, 'Exit codes')",
    )
    p.add_argument("--version", action="version", version=f"hybrid-opt {__version__}")
    p.add_argument(
        "--debug",
        action="store_true",
        help="show the traceback of an internal error (default: one line)",
    )
    sub = p.add_subparsers(dest="command", required=True)
    c = sub.add_parser(
        "check", help="validate a problem and report its start, goal and nominal path"
    )
    c.add_argument("problem", help="problem or task YAML file")
    c.set_defaults(func=cmd_check)
    s = sub.add_parser("solve", help="plan, certify and time a path")
    s.add_argument("problem", help="problem or task YAML file")
    s.add_argument(
        "--method",
        default="all",
        help=METHOD_HELP + "; the exit code follows the first of optimal, optimal_fast, "
        "greedy, nominal that ran (default: %(default)s)",
    )
    s.add_argument(
        "--out", help="output directory (default: out/<a safe slug of the problem name>)"
    )
    s.add_argument(
        "--objective",
        choices=["smooth", "margin", "fast"],
        help="override the problem's objective, for the optimal planner (default: the "
        "problem's own, smooth unless it says otherwise)",
    )
    s.add_argument(
        "--no-plots", action="store_true", help="do not write PNG figures (default: written)"
    )
    s.add_argument(
        "--no-timing",
        action="store_true",
        help="skip the TOPP-RA profiles; figures are kept (default: timed)",
    )
    s.add_argument(
        "--video",
        action="store_true",
        help="also write animation.mp4 (or .gif) of the optimal path (default: off)",
    )
    s.set_defaults(func=cmd_solve)
    b = sub.add_parser("bench", help="benchmarks and their speed targets")
    b.add_argument(
        "which",
        nargs="?",
        default=None,
        choices=BENCH_CHOICES,
        help="one benchmark at full size, or all of them (default: every benchmark at quick sizes)",
    )
    b.add_argument(
        "--quick",
        action="store_true",
        help="smaller sizes, for CI smoke runs (default: off when a benchmark is named)",
    )
    b.add_argument(
        "--problems",
        help="folder of the problem suite (default: the copy installed with the benchmarks)",
    )
    b.set_defaults(func=cmd_bench)
    vf = sub.add_parser(
        "verify", help="re-check a path or profile CSV before it goes to the machine"
    )
    vf.add_argument("problem", help="problem YAML file the CSV is for")
    vf.add_argument("file", help="a path or profile CSV (hybrid_opt's columns, any source)")
    vf.add_argument(
        "--path", help="a profile's planned path CSV (default: <method>_path.csv beside it)"
    )
    vf.add_argument(
        "--factor",
        type=int,
        default=10,
        help="points checked in each gap between rows, + 1 (default: %(default)s)",
    )
    vf.set_defaults(func=cmd_verify)
    v = sub.add_parser("view", help="open a finished run's report.html (no re-planning)")
    v.add_argument("outdir", help="a solve's output folder")
    v.add_argument(
        "--no-browser",
        action="store_true",
        help="only print the report's path (default: open it in the browser)",
    )
    v.set_defaults(func=cmd_view)
    commands = {"check": c, "solve": s, "bench": b, "verify": vf, "view": v}
    return p, {**commands, **_add_batch_parsers(sub)}


#: set by :func:`main` in ``os.environ`` (unless already set; so the processes it starts
#: inherit it) before numpy or CasADi load their OpenBLAS: the matrices here are small (9 x 9
#: per point, sparse MUMPS fronts), and a second BLAS thread only spins beside the forked
#: children (a solve of the paper's example: 7 % less CPU, 4 % less wall; paired runs). A
#: program that imports hybrid_opt without calling main keeps its own setting; results can
#: then differ from the command line's in the last bits (a sum in another order, ~1e-16).
BLAS_THREADS = {"OPENBLAS_NUM_THREADS": "1"}


#: a value of comma-separated numbers whose first is negative: ``-0.1,0,0``, ``-.5``, ``-3``
_NEGATIVE_VALUE = re.compile(
    r"-(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?(,\s*[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?)*"
)


def join_negative_values(argv: list[str]) -> list[str]:
    """``argv`` with each ``--option VALUE`` whose VALUE starts with ``-`` and reads as
    comma-separated numbers (``--orientation -0.1,0,0``) joined into ``--option=VALUE``:
    argparse would take such a VALUE for an option and report "expected one argument".
    Nothing after a ``--`` is changed."""
    out: list[str] = []
    k = 0
    while k < len(argv):
        token = argv[k]
        if token == "--":
            out.extend(argv[k:])
            break
        nxt = argv[k + 1] if k + 1 < len(argv) else None
        if (
            token.startswith("--")
            and "=" not in token
            and nxt is not None
            and _NEGATIVE_VALUE.fullmatch(nxt)
        ):
            out.append(f"{token}={nxt}")
            k += 2
            continue
        out.append(token)
        k += 1
    return out


def main(argv: list[str] | None = None) -> int:
    for key, value in BLAS_THREADS.items():
        os.environ.setdefault(key, value)
    parser, commands = build_parser()
    argv = join_negative_values(sys.argv[1:] if argv is None else list(argv))
    args, extra = parser.parse_known_args(argv)
    if extra:  # the command's own usage, not the top level's
        commands[args.command].error(f"unrecognized arguments: {' '.join(extra)}")
    try:
        with handle_signals():
            try:
                code = args.func(args)
            except Exception:
                # a signal handler raising inside a C extension (CasADi, during TOPP-RA) can
                # surface as another exception (SystemError): it is the interrupt
                stopped = pending()
                if stopped is not None:
                    raise stopped from None
                raise
            stopped = pending()
            if stopped is not None:  # its exception was swallowed where it was raised (a
                # weakref callback, a __del__) and the run went on: the exit still tells it
                _say(f"hybrid-opt: {stopped} (the run had gone on to its end): stopped")
                return stopped.exit_code
            return code
    except Interrupted as exc:
        _say(f"hybrid-opt: {exc}: stopped; the earlier outputs are as they were")
        return exc.exit_code
    except KeyboardInterrupt:  # raised before our handler was in place
        _say("hybrid-opt: interrupted by SIGINT: stopped")
        return 128 + signal.SIGINT
    except BrokenPipeError:  # `hybrid-opt check p.yaml | head -1`: the reader has gone
        _silence_stdout()
        return 128 + signal.SIGPIPE
    except InputError as exc:
        _say(f"hybrid-opt: error: {exc}")
        return exc.exit_code
    except HybridOptError as exc:
        _say(f"hybrid-opt: {type(exc).__name__}: {exc}")
        return exc.exit_code
    except Exception as exc:  # an internal error: a bug to report
        if args.debug:
            traceback.print_exc()
        text = " ".join(str(exc).split())[:300]
        hint = "" if args.debug else "; run with --debug for the traceback"
        _say(
            f"hybrid-opt: internal error: {type(exc).__name__}: {text}{hint} (please report it "
            "with the problem file)"
        )
        return EXIT_INTERNAL


def _say(line: str) -> None:
    """One line on stderr (a closed stderr is ignored: there is no one to tell)."""
    try:
        print(line, file=sys.stderr)
    except (BrokenPipeError, OSError):
        pass


def _silence_stdout() -> None:
    """Point stdout at /dev/null so that the interpreter's final flush stays quiet."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass


def console() -> None:
    """The ``hybrid-opt`` command: :func:`main`, then the process ends at once.

    Every file is written and closed by then and the children reaped; the exit handlers
    run, then the streams are flushed (a reader that has gone by then, a closed pipe, is
    ignored). What is skipped is the interpreter's teardown of its modules (CasADi,
    matplotlib: 0.2-0.3 s of a solve on a 2-core machine) and the join of
    non-daemon threads (``batch`` closes its Dask client and cluster before ``main``
    returns).

    The standard streams are made safe first (:func:`_standard_streams`). A signal is
    honoured to the last instruction: one received outside :func:`main`'s own handling
    (while the arguments are read, or once the run has ended) makes the exit ``128 +
    signum``, never 0, with one line and no traceback; the exit handlers and the final
    flush are not cut by it.
    """
    _standard_streams()
    with handle_signals():
        try:
            code = main()
        except Interrupted as exc:  # outside main's own handling (its arguments, its end)
            _say(f"hybrid-opt: {exc}: stopped")
            code = exc.exit_code
        try:
            with deferred():
                atexit._run_exitfuncs()  # CPython's own runner: os._exit would skip them
                _flush_streams()  # after the handlers: what they wrote too
        except Interrupted as exc:  # received after the run: the exit still says so
            _say(f"hybrid-opt: {exc}: stopped")
            _flush_streams()
            code = exc.exit_code
        stopped = pending()  # one whose exception an exit handler swallowed
        if stopped is not None and code != stopped.exit_code:
            _say(f"hybrid-opt: {stopped}: stopped")
            _flush_streams()
            code = stopped.exit_code
        os._exit(code)  # within the handlers: no instant is left to Python's own


def _flush_streams() -> None:
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError, AttributeError):  # closed, or no stream: no one to tell
            pass


#: the standard descriptors, the ``sys`` stream each one backs and how it is opened
_STANDARD = (
    (0, "stdin", os.O_RDONLY, "r"),
    (1, "stdout", os.O_WRONLY, "w"),
    (2, "stderr", os.O_WRONLY, "w"),
)


def _standard_streams() -> None:
    """A closed standard descriptor (``check p.yaml >&-``) opened on the null device, so
    that nothing written to it fails and no file the run opens takes its number (a child
    would write into that file); stdout and stderr write what their encoding cannot
    (``PYTHONIOENCODING=ascii`` and a problem named in Unicode) as backslash escapes."""
    for fd, name, flags, mode in _STANDARD:
        try:
            os.fstat(fd)
        except OSError:  # closed
            try:
                null = os.open(os.devnull, flags)
            except OSError:
                continue
            if null != fd:
                os.dup2(null, fd)
                os.close(null)
            if getattr(sys, name) is None:
                setattr(sys, name, open(fd, mode, closefd=False, errors="backslashreplace"))
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.reconfigure(errors="backslashreplace")
        except (AttributeError, ValueError, OSError):  # not a text file of the io module
            pass


if __name__ == "__main__":  # pragma: no cover
    console()
