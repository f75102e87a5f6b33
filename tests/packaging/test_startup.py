"""Start-up: ``import hybrid_opt`` loads none of the pipeline, and ``hybrid-opt
check`` of a plain problem imports neither the planners' CasADi, nor SciPy's interpolate
(nor SciPy at all), nor TOPP-RA, nor matplotlib. Each case runs in a fresh interpreter and
lists what it left in ``sys.modules``; the public API still resolves, lazily."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

import hybrid_opt as ho
from conftest import PROBLEMS, ROOT

HEAVY = ("scipy", "scipy.interpolate", "matplotlib", "matplotlib.pyplot", "toppra", "casadi")


def _loaded(code: str) -> dict:
    """Run ``code`` in a fresh interpreter; the heavy modules it imported, its exit code."""
    probe = (
        "import json, sys\n"
        f"{code}\n"
        f"print(json.dumps([m for m in {list(HEAVY)!r} if m in sys.modules]))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", probe], cwd=ROOT, capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_import_hybrid_opt_is_light():
    assert _loaded("import hybrid_opt") == []
    # the version the CLI prints, and the errors, need nothing more either
    assert _loaded("from hybrid_opt import __version__, InputError, ProblemFileError") == []


@pytest.mark.parametrize("name", ["paper.yaml", "nominal_ok.yaml", "detour.yaml"])
def test_check_imports_no_planner_timing_or_plotting(name):
    code = (
        "import contextlib, io\n"
        "from hybrid_opt.cli import main\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        f"    rc = main(['check', {str(PROBLEMS / name)!r}])\n"
        "assert rc == 0, rc\n"
    )
    assert _loaded(code) == []


def test_a_solve_times_and_draws_without_toppra_scipy_or_pyplot(tmp_path):
    """The timing is hybrid_opt.timing._topp and the greedy spline numpy: a whole solve (every
    method, profiles, figures) imports none of toppra, scipy, pyplot; in one
    process, so that the parent's modules are those of all the work."""
    out = tmp_path / "o"
    code = (
        "import contextlib, io, os\n"
        "os.environ['HYBRID_OPT_PARALLEL'] = '0'\n"
        "from hybrid_opt.cli import main\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        f"    rc = main(['solve', {str(PROBLEMS / 'paper.yaml')!r}, '--out', {str(out)!r}])\n"
        "assert rc == 0, rc\n"
    )
    assert _loaded(code) == ["matplotlib", "casadi"]  # not even scipy
    assert (out / "greedy_profile.csv").exists() and (out / "profiles.png").exists()


def _stub_names() -> set[str]:
    """The names ``hybrid_opt/__init__.pyi`` declares (its imports)."""
    import ast

    tree = ast.parse((ROOT / "hybrid_opt" / "__init__.pyi").read_text())
    return {a.name for n in tree.body if isinstance(n, ast.ImportFrom) for a in n.names}


def test_public_api_resolves_lazily():
    declared = _stub_names()
    assert set(ho.__all__) == declared and declared <= set(dir(ho))
    for name in ho.__all__:
        assert getattr(ho, name) is not None, name
    from hybrid_opt import Profile, plan_optimal, run, time_optimal_profile

    assert run.__module__ == "hybrid_opt.runs._pipeline"
    assert plan_optimal.__module__ == "hybrid_opt.planners._optimal"
    assert Profile.__module__ == "hybrid_opt.timing._profile"
    assert time_optimal_profile.__module__ == "hybrid_opt.timing._time_optimal"
    assert ho.problem.LIMITS["samples"] > 0  # a stage package as an attribute
    with pytest.raises(AttributeError, match="no_such_name"):
        ho.no_such_name  # noqa: B018
    with pytest.raises(ImportError):
        exec("from hybrid_opt import no_such_name", {})


STAGES = ("problem", "kinematics", "paths", "certify", "planners", "timing", "outputs", "runs")


@pytest.mark.parametrize("stage", STAGES)
def test_each_stage_door_names_resolve_to_objects_not_modules(stage):
    """Every name a stage's ``__init__`` exports resolves, and is the object, not a module of
    the same name (a private module may not shadow a public name)."""
    import importlib
    import types

    door = importlib.import_module(f"hybrid_opt.{stage}")
    assert door.__all__, stage
    for name in door.__all__:
        value = getattr(door, name)
        assert not isinstance(value, types.ModuleType), f"{stage}.{name} is a module"
        if isinstance(value, type | types.FunctionType):  # defined in the stage itself
            assert value.__module__.startswith(f"hybrid_opt.{stage}._"), name


def test_certify_path_stays_the_function_whichever_is_imported_first():
    """The planners import the certify stage's private modules first; the public function
    ``hybrid_opt.certify_path`` and the stage ``hybrid_opt.certify`` stay what they are."""
    code = (
        "import types\n"
        "import hybrid_opt.certify._certificate\n"
        "import hybrid_opt.planners._nominal\n"
        "import hybrid_opt as ho\n"
        "from hybrid_opt import certify_path\n"
        "assert certify_path is ho.certify_path is ho.certify.certify_path\n"
        "assert isinstance(ho.certify, types.ModuleType)\n"
        "assert certify_path.__module__ == 'hybrid_opt.certify._certificate'\n"
    )
    assert _loaded(code) == []


def test_the_command_line_runs_blas_on_one_thread_unless_told_otherwise():
    # numpy is not loaded before main() sets OPENBLAS_NUM_THREADS (it reads it when it loads)
    code = (
        "import os, sys, contextlib, io\n"
        "os.environ.pop('OPENBLAS_NUM_THREADS', None)\n"
        "import hybrid_opt.cli as cli\n"
        "before = 'numpy' in sys.modules\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        f"    rc = cli.main(['check', {str(PROBLEMS / 'paper.yaml')!r}])\n"
        "print(before, os.environ['OPENBLAS_NUM_THREADS'], len(os.listdir('/proc/self/task')))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["False", "1", "1"]  # one thread: no BLAS thread started
    preset = code.replace(
        "os.environ.pop('OPENBLAS_NUM_THREADS', None)", "os.environ['OPENBLAS_NUM_THREADS'] = '2'"
    )
    done = subprocess.run(
        [sys.executable, "-c", preset], cwd=ROOT, capture_output=True, text=True, timeout=120
    )
    assert done.stdout.split()[1] == "2"  # the user's setting stands
