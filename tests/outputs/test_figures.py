"""The figures drawn by other processes (a forked child, or the command's drawing process):
the same files as drawn in one, and a process that fails or hangs never loses a figure."""

from __future__ import annotations

import os
import pickle
import time

import pytest

import hybrid_opt._runtime.forked as forked
import hybrid_opt.outputs._drawer as drawer
import hybrid_opt.outputs._figure_draw as draw_module
import hybrid_opt.outputs._figures as plotting

FIGURES = ["delta.png", "measures.png", "platforms.png", "profiles.png"]


@pytest.fixture(autouse=True)
def alone(monkeypatch):
    """Forks allowed although an earlier test left a thread behind (Dask's offload pool)."""
    monkeypatch.setattr(forked, "_single_threaded", lambda: True)
    yield
    drawer.stop_drawer()  # one a test left unclaimed


@pytest.fixture(scope="module")
def drawn(paper_run):
    outcome, _, _ = paper_run
    return outcome


@pytest.fixture(params=["child", "drawer"])
def way(request, monkeypatch):
    """Who draws beside this process: a child forked by plot_results, or the drawing process
    started before (as the command starts it), which must be started after the test's
    patches: ``way.ready()``."""

    class Way:
        name = request.param

        def __init__(self):
            self.drawn = []  # what each Drawer.draw returned (None: it failed)

        def ready(self):
            monkeypatch.setattr(forked, "processors", lambda: 2)
            if self.name == "drawer":
                real = drawer.Drawer.draw

                def draw(d, *args, **kwargs):
                    out = real(d, *args, **kwargs)
                    self.drawn.append(out)
                    return out

                monkeypatch.setattr(drawer.Drawer, "draw", draw)
                drawer.start_drawer()
                assert drawer._prepared is not None

        def drew_there(self) -> bool:
            """The drawing process drew (or there was none to ask)."""
            return self.name == "child" or (len(self.drawn) == 1 and self.drawn[0] is not None)

    return Way()


@pytest.fixture
def no_leftovers():
    """No folder of a child's left in the temporary folder by the test."""
    import glob
    import tempfile

    pattern = os.path.join(tempfile.gettempdir(), "hybrid_opt-*")
    before = set(glob.glob(pattern))
    yield
    assert set(glob.glob(pattern)) - before == set()


def _draw(outcome, folder, meanwhile=None):
    return plotting.plot_results(
        folder, outcome.problem, outcome.results, outcome.profiles, meanwhile=meanwhile
    )


def _gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


def test_two_processes_draw_what_one_draws(drawn, way, tmp_path, monkeypatch):
    forks = []
    real_fork = os.fork

    def counting_fork():
        forks.append(1)
        return real_fork()

    monkeypatch.setattr(os, "fork", counting_fork)
    way.ready()
    paths = _draw(drawn, tmp_path / "two")
    monkeypatch.setattr(forked, "processors", lambda: 1)
    serial = _draw(drawn, tmp_path / "one")
    # one fork here: the delta and profiles child, or the drawing process (whose own child
    # is forked there)
    assert forks == [1]
    in_order = ["platforms.png", "delta.png", "measures.png", "profiles.png"]
    assert [p.name for p in paths] == [p.name for p in serial] == in_order
    for name in FIGURES:  # the same pixels (PNG bytes) however they were drawn
        assert (tmp_path / "two" / name).read_bytes() == (tmp_path / "one" / name).read_bytes()
    assert not [p for p in (tmp_path / "two").iterdir() if p.name.startswith(".")]
    assert way.drew_there()


def test_a_failing_child_leaves_the_figure_to_the_parent(drawn, way, tmp_path, monkeypatch):
    parent = os.getpid()
    real = draw_module.DRAW["profiles"]

    def fails_elsewhere(*args, **kwargs):
        if os.getpid() != parent:
            raise RuntimeError("a process that cannot draw")
        return real(*args, **kwargs)

    monkeypatch.setitem(draw_module.DRAW, "profiles", fails_elsewhere)
    way.ready()
    paths = _draw(drawn, tmp_path)
    assert sorted(p.name for p in paths) == FIGURES
    assert (tmp_path / "profiles.png").stat().st_size > 10_000


def test_a_hanging_child_is_killed_and_its_figure_drawn_here(
    drawn, way, tmp_path, monkeypatch, no_leftovers
):
    parent = os.getpid()
    real = draw_module.DRAW["profiles"]

    def hangs_elsewhere(*args, **kwargs):
        if os.getpid() != parent:
            time.sleep(60)
        return real(*args, **kwargs)

    monkeypatch.setattr(forked, "CHILD_TIMEOUT_S", 0.5)
    monkeypatch.setattr(drawer, "DRAW_TIMEOUT_S", 0.5)
    monkeypatch.setitem(draw_module.DRAW, "profiles", hangs_elsewhere)
    way.ready()
    t0 = time.monotonic()
    paths = _draw(drawn, tmp_path)
    assert time.monotonic() - t0 < 30
    assert sorted(p.name for p in paths) == FIGURES


def test_nothing_to_draw_in_the_child_is_no_figure(drawn, way, tmp_path):
    way.ready()
    outcome = drawn
    paths = plotting.plot_results(tmp_path, outcome.problem, outcome.results, {})
    assert "profiles.png" not in [p.name for p in paths]
    assert not (tmp_path / "profiles.png").exists()
    assert way.drew_there()


def test_meanwhile_runs_here_once_while_the_child_draws(drawn, way, tmp_path, monkeypatch):
    """``meanwhile`` (the run's CSV files) is called once, in this process, after the
    drawing started elsewhere and before this process's own figures."""
    parent = os.getpid()
    calls = []
    way.ready()
    real_start = forked.start

    def start(work, *args, **kwargs):
        calls.append("child started")
        return real_start(work, *args, **kwargs)

    def meanwhile():
        calls.append(("meanwhile", os.getpid(), (tmp_path / "platforms.png").exists()))

    monkeypatch.setattr(forked, "start", start)
    paths = _draw(drawn, tmp_path, meanwhile=meanwhile)
    started = ["child started"] if way.name == "child" else []  # the drawer was, before
    assert calls == [*started, ("meanwhile", parent, False)]
    assert sorted(p.name for p in paths) == FIGURES
    assert way.drew_there()


def test_an_error_in_meanwhile_kills_the_child_and_is_raised(drawn, way, tmp_path, monkeypatch):
    children = []
    way.ready()
    real_start = forked.start

    def start(work, *args, **kwargs):
        child = real_start(work, *args, **kwargs)
        children.append(child)
        return child

    def meanwhile():
        raise OSError("disk full")

    monkeypatch.setattr(forked, "start", start)
    if way.name == "drawer":
        children.append(drawer._prepared._child)
    with pytest.raises(OSError, match="disk full"):
        _draw(drawn, tmp_path, meanwhile=meanwhile)
    assert len(children) == 1 and children[0] is not None
    assert children[0]._status == -9  # killed, reaped
    assert not children[0].folder.exists()
    assert not list(tmp_path.iterdir())  # nothing drawn here


class _PlainOnly(pickle.Unpickler):
    """Unpickles numbers, text, containers and numpy arrays, nothing else."""

    def find_class(self, module, name):
        if module == "numpy" or module.startswith("numpy._core") or module == "builtins":
            return super().find_class(module, name)
        raise pickle.UnpicklingError(f"{module}.{name} is not plain data")


@pytest.mark.parametrize("name", ["paper", "payload"])
def test_the_drawing_process_gets_plain_data_only(name, paper_run, tmp_path):
    """What is sent to the drawing process unpickles with numpy and the built-ins alone:
    it needs nothing of the stages (a forces figure under a load included)."""
    import io

    from conftest import PROBLEMS
    from hybrid_opt.problem import load_problem
    from hybrid_opt.runs import run

    if name == "paper":
        outcome = paper_run[0]
    else:
        outcome = run(load_problem(PROBLEMS / "payload.yaml"), "optimal", children=False)
    jobs = plotting._computed(
        plotting.figure_jobs(outcome.problem, outcome.results, outcome.profiles)
    )
    names = [j[0] for j in jobs]
    assert names[:4] == ["platforms", "delta", "measures", "profiles"]
    assert ("forces" in names) == (name == "payload")
    back = _PlainOnly(io.BytesIO(pickle.dumps(jobs))).load()
    paths = draw_module.draw(tmp_path / "back", back)
    direct = draw_module.draw(tmp_path / "direct", jobs)
    for a, b in zip(paths, direct, strict=True):
        assert a.read_bytes() == b.read_bytes()


def test_an_unclaimed_drawing_process_is_stopped(monkeypatch):
    monkeypatch.setattr(forked, "processors", lambda: 2)
    drawer.start_drawer()
    waiting = drawer._prepared
    assert waiting is not None
    drawer.start_drawer()  # a second start while one waits: the same one
    assert drawer._prepared is waiting
    pid = waiting._child.pid
    drawer.stop_drawer()
    assert drawer._prepared is None and _gone(pid)
    assert waiting._child._status == -9


def test_no_drawing_process_on_one_processor(monkeypatch):
    monkeypatch.setattr(forked, "processors", lambda: 1)
    drawer.start_drawer()
    assert drawer._prepared is None
    assert drawer.figure_imports() == (*drawer.IMPORTS, *drawer._OWN_IMPORTS)


def test_every_tick_made_is_drawn_and_the_pixels_are_matplotlibs(drawn, tmp_path, monkeypatch):
    """The figures' locator leaves out the ticks beyond the view that MaxNLocator adds (a
    tick object each, never drawn): every tick of every axes lies in its view, and the
    figures are the pixels matplotlib's own MaxNLocator draws."""
    import numpy as np
    from matplotlib.ticker import MaxNLocator

    monkeypatch.setattr(forked, "processors", lambda: 1)  # every figure drawn here
    figs = []
    save = draw_module._save

    def keep(fig, target, *args):
        figs.append(fig)
        return save(fig, target, *args)

    monkeypatch.setattr(draw_module, "_save", keep)
    _draw(drawn, tmp_path / "ours")
    assert len(figs) == 4
    for fig in figs:
        for ax in fig.axes:
            for axis in (ax.xaxis, ax.yaxis):
                lo, hi = sorted(axis.get_view_interval())
                locs = np.asarray(axis.get_majorticklocs())
                assert 2 <= len(locs) <= draw_module.TICK_BINS + 1
                slack = 1e-9 * (hi - lo)
                assert np.all((locs >= lo - slack) & (locs <= hi + slack)), (lo, hi, locs)
    monkeypatch.setattr(draw_module, "_save", save)
    monkeypatch.setattr(draw_module, "_InViewLocator", MaxNLocator)
    _draw(drawn, tmp_path / "theirs")
    for name in FIGURES:
        assert (tmp_path / "ours" / name).read_bytes() == (tmp_path / "theirs" / name).read_bytes()


@pytest.mark.slow
@pytest.mark.parametrize(
    "name, figures",
    [("paper", FIGURES), ("task_square", ["profiles.png", "task.png"])],
)
def test_a_solve_draws_through_its_drawing_process(name, figures, tmp_path):
    """``hybrid-opt solve`` of a problem and of a task, each in a process of its own: the
    drawing process draws the figures, the command never imports matplotlib, and the files
    are those of a solve drawn in one process (``HYBRID_OPT_PARALLEL=0``)."""
    import subprocess
    import sys

    from conftest import PROBLEMS, ROOT

    script = (
        "import os, sys\n"
        "import hybrid_opt.outputs._drawer as d\n"
        "used = []\n"
        "real = d.Drawer.draw\n"
        "def draw(self, *args, **kwargs):\n"
        "    out = real(self, *args, **kwargs)\n"
        "    used.append(None if out is None else sorted(p.name for p in out))\n"
        "    return out\n"
        "d.Drawer.draw = draw\n"
        "from hybrid_opt.cli import main\n"
        "rc = main(['solve', sys.argv[1], '--out', sys.argv[2]])\n"
        "print(rc, used, 'matplotlib' in sys.modules)\n"
    )
    problem = str(PROBLEMS / f"{name}.yaml")
    env = {k: v for k, v in os.environ.items() if k != "HYBRID_OPT_PARALLEL"}
    runs = {}
    for label, extra in (("drawer", {}), ("one", {"HYBRID_OPT_PARALLEL": "0"})):
        proc = subprocess.run(
            [sys.executable, "-c", script, problem, str(tmp_path / label)],
            cwd=ROOT,
            env={**env, **extra},
            capture_output=True,
            text=True,
            timeout=600,
        )
        assert proc.returncode == 0, proc.stderr
        runs[label] = proc.stdout.strip().splitlines()[-1]
    assert runs["drawer"] == f"0 [{figures!r}] False"
    assert runs["one"] == "0 [] True"
    for fig in figures:
        assert (tmp_path / "drawer" / fig).read_bytes() == (tmp_path / "one" / fig).read_bytes()


def test_a_drawing_process_gone_before_its_jobs_leaves_them_here(drawn, tmp_path, monkeypatch):
    """Killed while it waits (the pipe then has no reader): the figures are drawn here, and
    ``meanwhile`` still runs once."""
    import signal

    monkeypatch.setattr(forked, "processors", lambda: 2)
    drawer.start_drawer()
    pid = drawer._prepared._child.pid
    os.kill(pid, signal.SIGKILL)  # the jobs (over 64 kB) meet a closed pipe, at once or soon
    calls = []
    paths = _draw(drawn, tmp_path, meanwhile=lambda: calls.append(os.getpid()))
    assert calls == [os.getpid()]
    assert sorted(p.name for p in paths) == FIGURES
    assert drawer._prepared is None


def test_near_constant_axes_keep_matplotlibs_labels():
    """Data constant but for rounding: the labels' decimals come from all of MaxNLocator's
    ticks (those beyond the view too), so the pixels are those of matplotlib's own locator
    and formatter (without that, the first four of these were drawn otherwise)."""
    import io

    import numpy as np
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator, ScalarFormatter

    def png(locator, formatter, y) -> bytes:
        fig = Figure(figsize=(3, 2))
        FigureCanvasAgg(fig)
        ax = fig.subplots()
        for axis in (ax.xaxis, ax.yaxis):
            axis.set_major_locator(locator(draw_module.TICK_BINS, steps=[1, 2, 2.5, 5, 10]))
            axis.set_major_formatter(formatter())
        ax.plot(np.linspace(0, 1, len(y)), y)
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=50)
        return buf.getvalue()

    spans = [  # near-constant data (the ends of random series that broke it)
        (8.887632939974486, 8.887632939974887),
        (1.2963489732759206, 1.2963489732760425),
        (871.9186795105445, 871.9186795106392),
        (-52.27652644440168, -52.276526444392836),
        (3.0, 3.0 + 2e-15),
    ]
    for lo, hi in spans:
        y = np.linspace(lo, hi, 50)
        ours = png(draw_module._InViewLocator, draw_module._FullTicksFormatter, y)
        assert ours == png(MaxNLocator, ScalarFormatter, y), (lo, hi)


def test_the_drawing_process_draws_what_its_child_cannot(drawn, tmp_path, monkeypatch):
    """The drawing process's own child fails: the drawing process draws its figures, and
    the command gets them all from it."""
    monkeypatch.setattr(forked, "processors", lambda: 2)
    here = os.getpid()
    real = draw_module.DRAW["profiles"]

    def fails_in_its_child(*args, **kwargs):
        if os.getpid() != here and os.getppid() != here:  # the drawing process's child
            raise RuntimeError("the drawing process's child cannot draw")
        return real(*args, **kwargs)

    monkeypatch.setitem(draw_module.DRAW, "profiles", fails_in_its_child)
    results = []
    real_draw = drawer.Drawer.draw

    def draw(d, *args, **kwargs):
        results.append(real_draw(d, *args, **kwargs))
        return results[-1]

    monkeypatch.setattr(drawer.Drawer, "draw", draw)
    drawer.start_drawer()
    paths = _draw(drawn, tmp_path / "out")
    assert len(results) == 1 and results[0] is not None  # all four from the drawing process
    assert sorted(p.name for p in paths) == FIGURES
    assert (tmp_path / "out" / "profiles.png").stat().st_size > 10_000


def test_a_killed_drawing_process_leaves_no_folder(drawn, tmp_path, monkeypatch, no_leftovers):
    """The drawing process is killed while its own child still draws (both hang): the
    child's folder, inside the drawing process's, goes with it; the figures are drawn here."""
    monkeypatch.setattr(forked, "processors", lambda: 2)
    monkeypatch.setattr(drawer, "DRAW_TIMEOUT_S", 1.0)
    here = os.getpid()
    for name in ("platforms", "profiles"):  # one of each process's
        real = draw_module.DRAW[name]

        def hangs_elsewhere(*args, _real=real, **kwargs):
            if os.getpid() != here:
                time.sleep(60)
            return _real(*args, **kwargs)

        monkeypatch.setitem(draw_module.DRAW, name, hangs_elsewhere)
    drawer.start_drawer()
    t0 = time.monotonic()
    paths = _draw(drawn, tmp_path)
    assert time.monotonic() - t0 < 30
    assert sorted(p.name for p in paths) == FIGURES
    time.sleep(0.3)  # the drawing process's child dies with it (PDEATHSIG)


def test_a_forked_child_of_the_command_has_no_drawing_process(monkeypatch):
    """A planning child (any child the command forks) does not inherit the drawing process:
    it could neither claim nor stop it, and holds no end of its pipe."""
    monkeypatch.setattr(forked, "processors", lambda: 2)
    drawer.start_drawer()
    fd = drawer._prepared._fd
    child = forked.call(lambda: (drawer.claim() is None, _fd_open(fd)))
    assert child is not None
    assert child.result() == (True, False)
    assert drawer._prepared is not None and _fd_open(fd)  # the command's own, still waiting


def _fd_open(fd: int) -> bool:
    try:
        os.fstat(fd)
    except OSError:
        return False
    return True
