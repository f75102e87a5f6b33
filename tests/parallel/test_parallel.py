"""Work shared with forked children: planned paths pickle as the call that built
them, a child's value comes back with the shared objects as themselves, a failing child's
work is done here, and a solve in several processes writes what one process writes."""

from __future__ import annotations

import dataclasses
import json
import os
import pickle
import threading

import numpy as np
import pytest

import hybrid_opt._runtime.forked as forked
from hybrid_opt.paths._planned import PlannedPath, offset_path
from hybrid_opt.planners._greedy import smoothed_greedy_path
from hybrid_opt.planners._optimal import plan_optimal
from hybrid_opt.runs import _pipeline as pipeline

PARENT = os.getpid()


@pytest.fixture
def two(monkeypatch):
    """Two processors and no other thread (an earlier test may leave Dask's offload pool)."""
    monkeypatch.setattr(forked, "processors", lambda: 2)
    monkeypatch.setattr(forked, "_single_threaded", lambda: True)
    monkeypatch.delenv("HYBRID_OPT_PARALLEL", raising=False)


@pytest.fixture
def forks(monkeypatch) -> list:
    """The forks this test makes, one entry each (os.fork counted)."""
    made: list = []
    real_fork = os.fork

    def counting_fork():
        made.append(1)
        return real_fork()

    monkeypatch.setattr(os, "fork", counting_fork)
    return made


@pytest.fixture
def calls(monkeypatch) -> list:
    """The children :func:`forked.call` returns in this test (None where it did not fork)."""
    made: list = []
    real = forked.call

    def recording(fn, shared=None, timeout_s=None):
        child = real(fn, shared, timeout_s)
        made.append(child)
        return child

    monkeypatch.setattr(forked, "call", recording)
    return made


def _same_curve(a: PlannedPath, b: PlannedPath) -> None:
    u = np.linspace(0.0, 1.0, 1237)
    for x, y in zip(a.curve(u), b.curve(u), strict=True):
        assert np.array_equal(x, y)
    assert (a.derivatives is None) == (b.derivatives is None)
    if a.derivatives is not None:
        for x, y in zip(a.derivatives(u, 3), b.derivatives(u, 3), strict=True):
            assert np.array_equal(x, y)
    assert np.array_equal(a.u, b.u) and np.array_equal(a.poses, b.poses)
    assert a.method == b.method


def test_every_planned_path_pickles_as_the_same_path(paper_run):
    outcome, _, _ = paper_run
    problem = outcome.problem
    for result in outcome.results.values():
        back = pickle.loads(pickle.dumps(result))
        _same_curve(result.path, back.path)
        assert back.certificate == result.certificate
        assert back.status == result.status and back.reason == result.reason
    greedy = outcome.results["greedy"].path
    smooth = smoothed_greedy_path(problem, greedy)
    _same_curve(smooth, pickle.loads(pickle.dumps(smooth)))  # a path built from a path


def test_a_path_without_a_recipe_says_why_it_does_not_pickle(paper):
    path = offset_path(
        paper,
        "hand-made",
        [0.0, 1.0],
        lambda u, k: np.zeros((len(u), 3)),
        lambda u, k: np.ones((len(u), 3)),
    )
    with pytest.raises(TypeError, match="hand-made path cannot be pickled"):
        pickle.dumps(path)


def test_a_child_returns_its_value_with_the_shared_objects_as_themselves(two):
    big = np.arange(10.0)
    child = forked.call(lambda: {"pid": os.getpid(), "big": big, "sum": big.sum()}, {"big": big})
    assert child is not None
    value = child.result({"big": big})
    assert value["pid"] != PARENT
    assert value["big"] is big  # by name, not a copy
    assert value["sum"] == 45.0
    assert not child.folder.exists()


def test_a_failing_child_raises_child_failed(two):
    def fails():
        raise ValueError("no")

    child = forked.call(fails)
    with pytest.raises(forked.ChildFailed, match="ended with code 1"):
        child.result()
    assert not child.folder.exists()


def test_share_does_a_failed_childs_job_here_and_keeps_the_order(two):
    def where(tag, fail_in_child=False):
        def job():
            if fail_in_child and os.getpid() != PARENT:
                raise RuntimeError("a child that cannot")
            return tag, os.getpid() == PARENT

        return job

    ran = []
    values = forked.share(
        [where("a"), where("b", fail_in_child=True), where("c")],
        meanwhile=lambda: ran.append(os.getpid()),
    )
    assert values == [("a", False), ("b", True), ("c", False)]  # b redone here, a, c children
    assert ran == [PARENT]


def test_share_kills_the_children_when_this_process_fails(two, calls):
    def slow():
        import time

        time.sleep(30)

    def breaks():
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        forked.share([slow, slow], meanwhile=breaks)
    pids = [child.pid for child in calls]
    assert len(pids) == 2
    for pid in pids:  # reaped: no such child any more
        with pytest.raises(ChildProcessError):
            os.waitpid(pid, os.WNOHANG)


def test_no_fork_with_another_thread_or_when_switched_off(monkeypatch):
    monkeypatch.setattr(forked, "processors", lambda: 2)
    monkeypatch.delenv("HYBRID_OPT_PARALLEL", raising=False)
    stop = threading.Event()
    other = threading.Thread(target=stop.wait)
    other.start()
    try:
        assert not forked.enabled()  # a forked child would get this thread's locks, not it
    finally:
        stop.set()
        other.join()
    monkeypatch.setattr(forked, "_single_threaded", lambda: True)
    assert forked.enabled()
    for off in ("0", "false", "Off"):
        monkeypatch.setenv("HYBRID_OPT_PARALLEL", off)
        assert not forked.enabled()
        assert forked.call(lambda: 1) is None
        assert forked.share([lambda: os.getpid()]) == [PARENT]


def _strip_times(value):
    """``value`` without the entries that measure time (``*time_s``): they differ per run."""
    if isinstance(value, dict):
        return {k: _strip_times(v) for k, v in value.items() if not k.endswith("time_s")}
    if isinstance(value, list):
        return [_strip_times(v) for v in value]
    return value


def test_a_solve_in_several_processes_writes_what_one_process_writes(
    paper, tmp_path, monkeypatch, two, forks
):
    monkeypatch.setattr(pipeline, "_fresh", lambda: True)  # as in a new process
    several = pipeline.run(paper, "all", out=tmp_path / "several")
    # planning and timing: optimal_fast alone, the other three together; the profiles figure
    assert len(forks) == 3
    monkeypatch.setenv("HYBRID_OPT_PARALLEL", "0")
    one = pipeline.run(paper, "all", out=tmp_path / "one")
    assert len(forks) == 3
    assert list(several.runs) == list(one.runs) == ["nominal", "greedy", "optimal", "optimal_fast"]
    assert _strip_times(several.summaries()) == _strip_times(one.summaries())
    for name in (
        "summary.json",
        "optimal_path.csv",
        "optimal_fast_profile.csv",
        "greedy_profile.csv",
    ):
        a, b = (tmp_path / d / name for d in ("several", "one"))
        if name == "summary.json":
            ja, jb = (json.loads(p.read_text())["results"] for p in (a, b))
            assert _strip_times(ja) == _strip_times(jb)
        else:
            assert a.read_bytes() == b.read_bytes()
    for name in ("delta.png", "platforms.png", "measures.png", "profiles.png"):
        assert (tmp_path / "several" / name).read_bytes() == (tmp_path / "one" / name).read_bytes()


def test_a_planner_that_fails_in_its_child_is_planned_here(paper, monkeypatch, two):
    real = pipeline.PLANNERS["optimal_fast"]
    calls = []

    def fails_in_a_child(problem):
        calls.append(os.getpid())
        if os.getpid() != PARENT:
            os._exit(3)  # a crash: no value, no exception
        return real(problem)

    monkeypatch.setitem(pipeline.PLANNERS, "optimal_fast", fails_in_a_child)
    results = pipeline.plan_all(paper, ["optimal", "optimal_fast"], meanwhile=lambda: None)
    assert list(results) == ["optimal", "optimal_fast"]
    assert calls == [PARENT]  # the child's call died with it; the parent's is recorded
    assert results["optimal_fast"].certified


def test_planning_stays_here_once_an_nlp_is_built(paper, monkeypatch, two, forks):
    plan_optimal(paper)  # an NLP built in this process
    pipeline.run(paper, ["nominal", "optimal"], timing=False)
    assert forks == []  # the NLPs cached in this process are used, not built again


def test_a_fresh_process_plans_and_times_in_children(paper, monkeypatch, two, forks):
    monkeypatch.setattr(pipeline, "_fresh", lambda: True)  # as in a new process
    real = pipeline.time_result

    def where(problem, result):  # the timing note says which process timed it
        outcome = real(problem, result)
        return dataclasses.replace(outcome, note=f"{outcome.note} in {os.getpid()}")

    monkeypatch.setattr(pipeline, "time_result", where)
    outcome = pipeline.run(paper, ["greedy", "optimal_fast"])  # no figures: nothing to import
    assert len(forks) == 2  # greedy in one child, optimal_fast in another
    pids = {m: int(r.timing.note.split(" in ")[1]) for m, r in outcome.runs.items()}
    assert PARENT not in pids.values() and len(set(pids.values())) == 2
    assert all(r.timing.profile is not None for r in outcome.runs.values())


def test_planners_run_and_fail_in_the_order_asked(paper, monkeypatch, two):
    order = []

    def failing(name):
        def plan(problem):
            order.append(name)
            raise ValueError(name)

        return plan

    for name in ("nominal", "optimal_fast"):
        monkeypatch.setitem(pipeline.PLANNERS, name, failing(name))
    for fork in (False, True):  # here, or in children that both fail
        order.clear()
        with pytest.raises(ValueError, match="nominal"):
            pipeline.plan_all(paper, ["nominal", "optimal_fast"], fork=fork)
        assert order == ["nominal"]  # redone here: the first one asked for raises first


def test_a_recipe_keeps_its_own_copy_of_the_arrays(paper):
    from hybrid_opt.planners._greedy import piecewise_linear_path

    u = np.linspace(0.0, 1.0, 5)
    offsets, deltas = np.zeros((5, 3)), np.full((5, 3), 0.5)
    path = piecewise_linear_path(paper, "greedy", u, offsets, deltas)
    offsets[2] = 7.0  # the caller goes on with its array
    back = pickle.loads(pickle.dumps(path))
    assert np.array_equal(back.poses, path.poses)


def test_a_child_dies_with_its_parent_even_by_sigkill(tmp_path):
    import signal
    import subprocess
    import sys
    import time

    code = (
        "import os, sys, time\n"
        "import hybrid_opt._runtime.forked as forked\n"
        "forked.processors = lambda: 2\n"
        "child = forked.call(lambda: time.sleep(60))\n"
        "print(child.pid, flush=True)\n"
        "time.sleep(60)\n"
    )
    # its folder stays behind (docs/performance.md says so): in tmp_path, not in /tmp
    env = {**os.environ, "HYBRID_OPT_PARALLEL": "1", "TMPDIR": str(tmp_path)}
    parent = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, env=env)
    try:
        pid = int(parent.stdout.readline())
        os.kill(parent.pid, signal.SIGKILL)
        parent.wait(10)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:
            try:
                os.kill(pid, 0)
            except ProcessLookupError:
                break
            time.sleep(0.05)
        else:
            os.kill(pid, signal.SIGKILL)
            pytest.fail("the child outlived its SIGKILLed parent")
    finally:
        parent.kill()


def test_a_fork_that_cannot_start_leaves_no_child_behind(two, monkeypatch, calls):
    import tempfile

    made = []
    real = tempfile.mkdtemp

    def second_fails(*args, **kwargs):
        if made:
            raise OSError(28, "No space left on device")
        made.append(real(*args, **kwargs))
        return made[-1]

    monkeypatch.setattr(tempfile, "mkdtemp", second_fails)
    values = forked.share([lambda: os.getpid(), lambda: os.getpid()], meanwhile=lambda: None)
    pids = [child.pid if child is not None else None for child in calls]
    assert values[0] != PARENT and values[1] == PARENT  # the second one done here
    assert pids[0] is not None and pids[1] is None
    assert not os.path.exists(made[0])
    with pytest.raises(ChildProcessError):  # the first child reaped
        os.waitpid(pids[0], os.WNOHANG)


def test_children_false_does_everything_here(paper, tmp_path, monkeypatch, two, forks):
    monkeypatch.setattr(pipeline, "_fresh", lambda: True)
    pipeline.run(paper, ["greedy", "optimal"], out=tmp_path, children=False)
    assert forks == []  # not for planning, timing, nor the figures
    assert forked.enabled()  # and forking is allowed again afterwards
    assert (tmp_path / "profiles.png").exists() and (tmp_path / "platforms.png").exists()


def test_one_group_with_nothing_to_import_is_planned_here(paper, monkeypatch, two, forks):
    monkeypatch.setattr(pipeline, "_fresh", lambda: True)  # as in a new process
    outcome = pipeline.run(paper, ["nominal"], timing=False)  # one group, no figures
    assert forks == []  # a child would have overlapped nothing
    assert outcome.runs["nominal"].result.method == "nominal"


def test_planning_children_wait_as_long_as_the_work_takes(paper, two, calls):
    pipeline.plan_and_time(paper, ["nominal", "optimal_fast"], timing=False, meanwhile=lambda: 0)
    assert [c.timeout_s for c in calls] == [pipeline.PLAN_TIMEOUT_S] * 2
    assert pipeline.PLAN_TIMEOUT_S >= 3600 > forked.CHILD_TIMEOUT_S
