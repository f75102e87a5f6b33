"""The import contract: stages layered as pyproject's ``[tool.importlinter]`` says, in every
scope (module level, inside functions, under TYPE_CHECKING), and no import circle at all.

The checker reads the source with :mod:`ast` (nothing is imported), so an import that only
runs in a rare branch counts as much as one at the top of a module. A stage's door
(``__init__``) loads its private modules lazily: the names in its ``submod_attrs`` count as
its imports. The tests below plant an upward import and a circle in a copy of the package
to show that the checker, and ``lint-imports`` on the same contract, fail on them.
"""

from __future__ import annotations

import ast
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from conftest import ROOT

PACKAGE = "hybrid_opt"


def contract_layers(pyproject: Path = ROOT / "pyproject.toml") -> list[list[str]]:
    """The layers of the contract, high to low; each a list of independent stages."""
    config = tomllib.loads(pyproject.read_text())["tool"]["importlinter"]
    (contract,) = [c for c in config["contracts"] if c["type"] == "layers"]
    return [[s.strip() for s in layer.split("|")] for layer in contract["layers"]]


def _module_name(root: Path, file: Path) -> str:
    parts = list(file.relative_to(root.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _door_imports(tree: ast.Module, name: str) -> set[str]:
    """The private modules a lazy door names in ``submod_attrs={...}``."""
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.keyword) and node.arg == "submod_attrs":
            if isinstance(node.value, ast.Dict):
                out |= {f"{name}.{k.value}" for k in node.value.keys if isinstance(k, ast.Constant)}
    return out


def import_graph(root: Path) -> dict[str, set[str]]:
    """Every module of the package under ``root`` -> the package's modules it imports."""
    files = {_module_name(root, f): f for f in root.rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, file in files.items():
        tree = ast.parse(file.read_text(), str(file))
        package = name if file.name == "__init__.py" else name.rpartition(".")[0]
        found = _door_imports(tree, name)
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                found |= {a.name for a in node.names}
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")[: len(package.split(".")) - node.level + 1]
                    module = ".".join([*base, *([node.module] if node.module else [])])
                else:
                    module = node.module or ""
                for a in node.names:  # ``from pkg import module`` imports the module
                    found.add(f"{module}.{a.name}" if f"{module}.{a.name}" in files else module)
        graph[name] = {m for m in found if m in files and m != name}
    return graph


def _stage(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else None


def upward_imports(graph: dict[str, set[str]], layers: list[list[str]]) -> list[str]:
    """Each import that goes up a layer, or across between independent stages, or from a
    module whose stage is in no layer."""
    rank = {s: i for i, layer in enumerate(layers) for s in layer}
    bad = []
    for module, imported in sorted(graph.items()):
        here = _stage(module)
        if here is None:
            continue  # the top-level door: it imports nothing statically
        if here not in rank:
            bad.append(f"{module}: stage {here!r} is in no layer of the contract")
            continue
        for other in sorted(imported):
            there = _stage(other)
            if there is None or there == here:
                continue
            if there not in rank or rank[there] <= rank[here]:
                bad.append(f"{module} -> {other} ({here} may not import {there})")
    return bad


def import_circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected groups of more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on.discard(w)
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                out.append(sorted(group))

    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10_000))
    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


#: what a stage may take from the top-level package itself (not its API: that is the stages')
TOP_LEVEL_ALLOWED = {"__version__"}
#: dynamic imports, read like import statements when their argument is a literal
DYNAMIC = {"import_module", "__import__", "load"}


def door_violations(root: Path) -> list[str]:
    """Imports of a stage's module that skip the doors: the top-level API (``import
    hybrid_opt``, ``from hybrid_opt import run``), another stage's private module
    (``hybrid_opt.paths._planned``; the private ``_runtime`` is every stage's), and dynamic
    imports of literal names (``importlib.import_module("hybrid_opt.runs")``) that go up."""
    files = {_module_name(root, f): f for f in root.rglob("*.py")}
    rank = {
        s: i
        for i, layer in enumerate(contract_layers(root.parent / "pyproject.toml"))
        for s in layer
    }
    bad = []
    for name, file in sorted(files.items()):
        here = _stage(name)
        if here is None or here in ("cli", "testing"):
            continue  # the top level and its command line may use the public API
        tree = ast.parse(file.read_text(), str(file))
        targets = []
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                targets += [(a.name, node.lineno) for a in node.names]
            elif isinstance(node, ast.ImportFrom) and not node.level and node.module:
                if node.module == PACKAGE:
                    names = {a.name for a in node.names} - TOP_LEVEL_ALLOWED
                    bad += [
                        f"{name}:{node.lineno}: from {PACKAGE} import {n}" for n in sorted(names)
                    ]
                else:
                    targets.append((node.module, node.lineno))
            elif isinstance(node, ast.Call):
                f = node.func
                called = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", "")
                arg = node.args[0] if node.args else None
                if (
                    called in DYNAMIC
                    and isinstance(arg, ast.Constant)
                    and isinstance(arg.value, str)
                ):
                    other = _stage(arg.value) if arg.value.startswith(PACKAGE) else None
                    if arg.value == PACKAGE or (
                        other not in (None, here) and rank.get(other, -1) <= rank.get(here, -1)
                    ):
                        bad.append(f"{name}:{node.lineno}: {called}({arg.value!r}) goes up")
                    targets.append((arg.value, node.lineno))
        for target, line in targets:
            if target == PACKAGE:
                bad.append(f"{name}:{line}: import {PACKAGE} (the top-level API)")
                continue
            parts = target.split(".")
            if parts[0] != PACKAGE or len(parts) < 3:
                continue
            if parts[1] not in (here, "_runtime") and parts[2].startswith("_"):
                bad.append(f"{name}:{line}: {target} is private to the stage {parts[1]}")
    return bad


def test_every_module_is_in_a_layer_and_no_import_goes_up():
    graph = import_graph(ROOT / PACKAGE)
    assert len(graph) > 50  # the whole package was read
    assert upward_imports(graph, contract_layers()) == []


def test_stages_import_each_other_only_through_their_doors():
    assert door_violations(ROOT / PACKAGE) == []


DOOR_PLANTS = {
    "the top-level API": "def _planted():\n    from hybrid_opt import run\n",
    "the bare package": "import hybrid_opt\n",
    "a dynamic import": "import importlib\nimportlib.import_module('hybrid_opt.runs')\n",
    "another stage's private module": "from hybrid_opt.paths._planned import offset_path\n",
}


@pytest.mark.parametrize("plant", DOOR_PLANTS)
def test_an_import_past_the_doors_is_found(tmp_path, plant):
    pkg = _copy(tmp_path)
    target = pkg / "certify" / "_certificate.py"
    target.write_text(target.read_text() + "\n\n" + DOOR_PLANTS[plant])
    bad = door_violations(pkg)
    assert len(bad) >= 1 and all("certify._certificate" in b for b in bad), bad


def test_no_import_circle_in_any_scope():
    assert import_circles(import_graph(ROOT / PACKAGE)) == []


def test_the_top_level_keeps_only_the_public_api_errors_results_testing_and_the_cli():
    top = sorted(p.name for p in (ROOT / PACKAGE).iterdir() if p.is_file())
    assert top == [
        "__init__.py",
        "__init__.pyi",
        "__main__.py",  # the console script's entry point
        "cli.py",
        "errors.py",
        "results.py",
        "testing.py",
    ]


def test_module_names_are_unique_and_name_no_function_they_export():
    """No two modules share a name; no module is named like a public name of its stage."""
    files = [p for p in (ROOT / PACKAGE).rglob("*.py") if p.name != "__init__.py"]
    stems = [p.stem.lstrip("_") for p in files]
    assert sorted({s for s in stems if stems.count(s) > 1}) == []
    import importlib

    for stage in {_stage(_module_name(ROOT / PACKAGE, p)) for p in files} - {None}:
        door = importlib.import_module(f"{PACKAGE}.{stage}")
        own = {p.stem.lstrip("_") for p in (ROOT / PACKAGE / stage).glob("*.py")}
        assert own & set(getattr(door, "__all__", ())) == set(), stage


PLANTED = {
    "module level": "from hybrid_opt.runs import run\n",
    "inside a function": "def _planted():\n    from hybrid_opt.planners import PLANNERS\n",
    "under TYPE_CHECKING": (
        "from typing import TYPE_CHECKING\n"
        "if TYPE_CHECKING:\n"
        "    from hybrid_opt.timing import Profile\n"
    ),
}


def _copy(tmp_path: Path) -> Path:
    shutil.copytree(
        ROOT / PACKAGE, tmp_path / PACKAGE, ignore=shutil.ignore_patterns("__pycache__")
    )
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    return tmp_path / PACKAGE


@pytest.mark.parametrize("scope", PLANTED)
def test_an_upward_import_in_any_scope_breaks_the_contract(tmp_path, scope):
    pkg = _copy(tmp_path)
    model = pkg / "kinematics" / "_model.py"
    model.write_text(model.read_text() + "\n\n" + PLANTED[scope])
    bad = upward_imports(import_graph(pkg), contract_layers(tmp_path / "pyproject.toml"))
    assert len(bad) == 1 and bad[0].startswith("hybrid_opt.kinematics._model -> "), bad
    lint = shutil.which("lint-imports", path=str(Path(sys.executable).parent))
    if lint is None:
        pytest.skip("lint-imports (import-linter, in the dev extra) is not installed")
    done = subprocess.run(
        [lint, "--no-cache"],
        cwd=tmp_path,
        env={"PYTHONPATH": str(tmp_path), "PATH": "/usr/bin:/bin"},
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 1 and "0 kept, 1 broken" in done.stdout, done.stdout + done.stderr


def test_an_import_circle_inside_a_stage_is_found(tmp_path):
    pkg = _copy(tmp_path)
    model = pkg / "kinematics" / "_model.py"  # the robot imports the model: close the circle
    model.write_text(
        model.read_text()
        + "\n\ndef _planted():\n    from hybrid_opt.kinematics._robot import Robot\n"
    )
    graph = import_graph(pkg)
    assert upward_imports(graph, contract_layers(tmp_path / "pyproject.toml")) == []
    circles = import_circles(graph)
    assert any(
        {"hybrid_opt.kinematics._model", "hybrid_opt.kinematics._robot"} <= set(c) for c in circles
    )


def test_the_real_tree_passes_lint_imports():
    lint = shutil.which("lint-imports", path=str(Path(sys.executable).parent))
    if lint is None:
        pytest.skip("lint-imports (import-linter, in the dev extra) is not installed")
    done = subprocess.run(
        [lint, "--no-cache"],
        cwd=ROOT,
        env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"},  # this tree, not an install
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0 and "1 kept, 0 broken" in done.stdout, done.stdout + done.stderr
