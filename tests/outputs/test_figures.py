"""The figures drawn in two processes: the same files as drawn in one, and a child that fails
or hangs never loses a figure."""

from __future__ import annotations

import os

import pytest

import hybrid_opt._runtime.forked as forked
import hybrid_opt.outputs._figures as plotting

FIGURES = ["delta.png", "measures.png", "platforms.png", "profiles.png"]


@pytest.fixture(autouse=True)
def alone(monkeypatch):
    """Forks allowed although an earlier test left a thread behind (Dask's offload pool)."""
    monkeypatch.setattr(forked, "_single_threaded", lambda: True)


@pytest.fixture(scope="module")
def drawn(paper_run):
    outcome, _, _ = paper_run
    return outcome


def _draw(outcome, folder):
    return plotting.plot_results(folder, outcome.problem, outcome.results, outcome.profiles)


def test_two_processes_draw_what_one_draws(drawn, tmp_path, monkeypatch):
    forks = []
    real_fork = os.fork

    def counting_fork():
        forks.append(1)
        return real_fork()

    monkeypatch.setattr(forked, "processors", lambda: 2)
    monkeypatch.setattr(os, "fork", counting_fork)
    paths = _draw(drawn, tmp_path / "two")
    monkeypatch.setattr(forked, "processors", lambda: 1)
    serial = _draw(drawn, tmp_path / "one")
    assert forks == [1]  # the profiles and delta figures were drawn by a child, once
    in_order = ["platforms.png", "delta.png", "measures.png", "profiles.png"]
    assert [p.name for p in paths] == [p.name for p in serial] == in_order
    for name in FIGURES:  # the same pixels (PNG bytes) however they were drawn
        assert (tmp_path / "two" / name).read_bytes() == (tmp_path / "one" / name).read_bytes()
    assert not [p for p in (tmp_path / "two").iterdir() if p.name.startswith(".")]


def test_a_failing_child_leaves_the_figure_to_the_parent(drawn, tmp_path, monkeypatch):
    parent = os.getpid()
    real = plotting.plot_profiles

    def fails_in_a_child(*args, **kwargs):
        if os.getpid() != parent:
            raise RuntimeError("a child that cannot draw")
        return real(*args, **kwargs)

    monkeypatch.setattr(forked, "processors", lambda: 2)
    monkeypatch.setattr(plotting, "plot_profiles", fails_in_a_child)
    paths = _draw(drawn, tmp_path)
    assert sorted(p.name for p in paths) == FIGURES
    assert (tmp_path / "profiles.png").stat().st_size > 10_000


def test_a_hanging_child_is_killed_and_its_figure_drawn_here(drawn, tmp_path, monkeypatch):
    import time

    parent = os.getpid()
    real = plotting.plot_profiles

    def hangs_in_a_child(*args, **kwargs):
        if os.getpid() != parent:
            time.sleep(60)
        return real(*args, **kwargs)

    monkeypatch.setattr(forked, "processors", lambda: 2)
    monkeypatch.setattr(forked, "CHILD_TIMEOUT_S", 0.5)
    monkeypatch.setattr(plotting, "plot_profiles", hangs_in_a_child)
    t0 = time.monotonic()
    paths = _draw(drawn, tmp_path)
    assert time.monotonic() - t0 < 30
    assert sorted(p.name for p in paths) == FIGURES


def test_nothing_to_draw_in_the_child_is_no_figure(drawn, tmp_path, monkeypatch):
    monkeypatch.setattr(forked, "processors", lambda: 2)
    outcome = drawn
    paths = plotting.plot_results(tmp_path, outcome.problem, outcome.results, {})
    assert "profiles.png" not in [p.name for p in paths]
    assert not (tmp_path / "profiles.png").exists()


def test_meanwhile_runs_here_once_while_the_child_draws(drawn, tmp_path, monkeypatch):
    """``meanwhile`` (the run's CSV files) is called once, in this process, after the child
    is started and before this process's own figures."""
    parent = os.getpid()
    calls = []
    real_start = forked.start

    def start(work, *args, **kwargs):
        calls.append("child started")
        return real_start(work, *args, **kwargs)

    def meanwhile():
        calls.append(("meanwhile", os.getpid(), (tmp_path / "platforms.png").exists()))

    monkeypatch.setattr(forked, "processors", lambda: 2)
    monkeypatch.setattr(forked, "start", start)
    paths = plotting.plot_results(
        tmp_path, drawn.problem, drawn.results, drawn.profiles, meanwhile=meanwhile
    )
    assert calls == ["child started", ("meanwhile", parent, False)]
    assert sorted(p.name for p in paths) == FIGURES


def test_an_error_in_meanwhile_kills_the_child_and_is_raised(drawn, tmp_path, monkeypatch):
    children = []
    real_start = forked.start

    def start(work, *args, **kwargs):
        child = real_start(work, *args, **kwargs)
        children.append(child)
        return child

    def meanwhile():
        raise OSError("disk full")

    monkeypatch.setattr(forked, "processors", lambda: 2)
    monkeypatch.setattr(forked, "start", start)
    with pytest.raises(OSError, match="disk full"):
        plotting.plot_results(
            tmp_path, drawn.problem, drawn.results, drawn.profiles, meanwhile=meanwhile
        )
    assert len(children) == 1 and children[0] is not None
    assert children[0]._status == -9  # killed, reaped
    assert not children[0].folder.exists()
    assert not list(tmp_path.iterdir())  # nothing drawn here


def test_every_tick_made_is_drawn_and_the_pixels_are_matplotlibs(drawn, tmp_path, monkeypatch):
    """The figures' locator leaves out the ticks beyond the view that MaxNLocator adds (a
    tick object each, never drawn): every tick of every axes lies in its view, and the
    figures are the pixels matplotlib's own MaxNLocator draws."""
    import numpy as np
    from matplotlib.ticker import MaxNLocator

    monkeypatch.setattr(forked, "processors", lambda: 1)  # every figure drawn here
    figs = []
    save = plotting._save

    def keep(fig, target, *args):
        figs.append(fig)
        return save(fig, target, *args)

    monkeypatch.setattr(plotting, "_save", keep)
    _draw(drawn, tmp_path / "ours")
    assert len(figs) == 4
    for fig in figs:
        for ax in fig.axes:
            for axis in (ax.xaxis, ax.yaxis):
                lo, hi = sorted(axis.get_view_interval())
                locs = np.asarray(axis.get_majorticklocs())
                assert 2 <= len(locs) <= plotting.TICK_BINS + 1
                slack = 1e-9 * (hi - lo)
                assert np.all((locs >= lo - slack) & (locs <= hi + slack)), (lo, hi, locs)
    monkeypatch.setattr(plotting, "_save", save)
    monkeypatch.setattr(plotting, "_InViewLocator", MaxNLocator)
    _draw(drawn, tmp_path / "theirs")
    for name in FIGURES:
        assert (tmp_path / "ours" / name).read_bytes() == (tmp_path / "theirs" / name).read_bytes()
