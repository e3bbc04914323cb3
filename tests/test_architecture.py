"""The one-way layering of ARCHITECTURE.md, checked on the source text of every module.

Layers, bottom to top (a module may import its own package and the packages of lower
layers, nothing else):

    0  plant, controllers   (side by side: neither imports the other)
    1  fmus
    2  cosim
    3  reports
    4  fxsmc                (the command line and the workflow's step functions)

Every import counts, also those inside functions (a lazy import is still a dependency).
`test_an_upward_import_is_caught` feeds the checker synthetic modules with an upward, a
sideways and a lazy upward import, so a checker that let them pass fails here.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
LAYERS = {"plant": 0, "controllers": 0, "fmus": 1, "cosim": 2, "reports": 3, "fxsmc": 4}
MAX_LINES = 420  # "about 400": a module a person can hold in their head


def imported_modules(source: str) -> list[tuple[int, str]]:
    """(line, dotted module) of every import in `source`, at any depth."""
    out = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            out += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: the project uses none, and the check would miss it
                out.append((node.lineno, "." * node.level + (node.module or "")))
            else:
                out.append((node.lineno, node.module or ""))
                # `from pkg import mod` may import the submodule pkg.mod
                out += [(node.lineno, f"{node.module}.{alias.name}") for alias in node.names]
    return out


def violations(package: str, where: str, source: str) -> list[str]:
    """The imports in the module `where` of `package` that go against the layer order."""
    own = LAYERS[package]
    problems, seen = [], set()
    for line, name in imported_modules(source):
        top = name.split(".")[0]
        if (line, top) in seen:  # one finding per import statement and package
            continue
        seen.add((line, top))
        if name.startswith("."):
            problems.append(f"{where}:{line}: relative import {name!r}; use the absolute name")
            continue
        if top not in LAYERS or top == package:
            continue
        if LAYERS[top] >= own:
            kind = "sideways" if LAYERS[top] == own else "upward"
            problems.append(f"{where}:{line}: {package} (layer {own}) imports {name} "
                            f"(layer {LAYERS[top]}): {kind}")
    return problems


def project_modules() -> list[tuple[str, Path]]:
    return [(pkg, path) for pkg in LAYERS for path in sorted((REPO / pkg).rglob("*.py"))]


def test_every_layer_package_exists():
    for pkg in LAYERS:
        assert (REPO / pkg / "__init__.py").is_file(), pkg


def test_no_import_against_the_layer_order():
    problems = []
    for pkg, path in project_modules():
        problems += violations(pkg, str(path.relative_to(REPO)), path.read_text())
    assert not problems, "\n".join(problems)


@pytest.mark.parametrize("package, source, expected", [
    ("cosim", "from reports.metrics import metrics_from_mcap\n", "upward"),
    ("reports", "import fxsmc.cli\n", "upward"),
    ("plant", "def f():\n    from cosim.recording import read_run\n", "upward"),
    ("plant", "from controllers import LAWS\n", "sideways"),
    ("controllers", "import plant.robot as r\n", "sideways"),
    ("fmus", "from fxsmc import bench\n", "upward"),
    ("cosim", "from . import loop\n", "relative"),
])
def test_an_upward_import_is_caught(package, source, expected):
    found = violations(package, "synthetic.py", source)
    assert len(found) == 1 and expected in found[0], found


@pytest.mark.parametrize("package, source", [
    ("fxsmc", "from reports.metrics import metrics_from_mcap\nimport cosim.loop\n"),
    ("reports", "from cosim.recording import read_run\nfrom plant.files import append_log\n"),
    ("fmus", "from controllers import build_law\nfrom plant.files import atomic_output\n"),
    ("cosim", "import numpy as np\nfrom cosim.scenario import Scenario\n"),
])
def test_downward_and_own_imports_pass(package, source):
    assert violations(package, "synthetic.py", source) == []


def _module_name(pkg: str, path: Path) -> str:
    rel = path.relative_to(REPO).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def test_no_import_cycle_between_modules():
    """Within the packages too: no module reaches itself through imports (e.g. the loop
    importing the FMU master while the master imports the loop)."""
    names = {_module_name(pkg, path): path for pkg, path in project_modules()}
    graph = {}
    for name, path in names.items():
        deps = {dep for _, dep in imported_modules(path.read_text()) if dep in names}
        graph[name] = deps - {name}

    def cycle_from(start):
        stack, seen = [(start, [start])], set()
        while stack:
            node, trail = stack.pop()
            for dep in graph[node]:
                if dep == start:
                    return trail + [start]
                if dep not in seen:
                    seen.add(dep)
                    stack.append((dep, trail + [dep]))
        return None

    cycles = [" -> ".join(c) for n in sorted(graph) if (c := cycle_from(n))]
    assert not cycles, "\n".join(cycles)


def test_modules_stay_small_or_say_why():
    """No module over MAX_LINES lines unless its docstring says it is one indivisible thing."""
    big = []
    for _pkg, path in project_modules():
        text = path.read_text()
        n = text.count("\n")
        doc = ast.get_docstring(ast.parse(text)) or ""
        if n > MAX_LINES and not re.search(r"\bindivisible\b", doc):
            big.append(f"{path.relative_to(REPO)}: {n} lines")
    assert not big, "\n".join(big)


def test_workflow_scripts_call_the_top_layer_only():
    """The Snakemake scripts are thin: one import of a step function from fxsmc or reports."""
    for path in sorted((REPO / "workflows" / "scripts").glob("*.py")):
        mods = {m.split(".")[0] for _, m in imported_modules(path.read_text())}
        assert mods <= {"fxsmc", "reports"}, (path.name, mods)


def _assignments(name: str) -> list[str]:
    """Where a module-level name is bound by an assignment, over every project module."""
    out = []
    for _pkg, path in project_modules():
        for node in ast.parse(path.read_text()).body:
            targets = (node.targets if isinstance(node, ast.Assign) else
                       [node.target] if isinstance(node, ast.AnnAssign) else [])
            if any(isinstance(t, ast.Name) and t.id == name for t in targets):
                out.append(str(path.relative_to(REPO)))
    return out


@pytest.mark.parametrize("name, home", [
    ("LAWS", "controllers/params.py"),
    ("PARAM_SETS", "controllers/params.py"),
    ("PAPER_INITIAL_STATE_RAD", "plant/trajectory.py"),
    ("PARAMETER_RENAMES", "fmus/spec.py"),
])
def test_one_source_per_fact(name, home):
    assert _assignments(name) == [home]


def test_the_papers_initial_state_is_written_once():
    """p(0) = (-1.6, -1, -0.5) rad as a literal tuple: only in plant/trajectory.py."""
    found = []
    for _pkg, path in project_modules():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Tuple) and len(node.elts) == 3:
                try:
                    value = ast.literal_eval(node)
                except ValueError:
                    continue
                if value == (-1.6, -1.0, -0.5):
                    found.append(str(path.relative_to(REPO)))
    assert found == ["plant/trajectory.py"]


def test_log_lines_and_atomic_writes_are_written_once():
    defs = {}
    for _pkg, path in project_modules():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.FunctionDef) and node.name in (
                    "_log", "append_log", "atomic_write_bytes", "atomic_write_text"):
                defs.setdefault(node.name, []).append(str(path.relative_to(REPO)))
    assert defs == {"append_log": ["plant/files.py"], "atomic_write_bytes": ["plant/files.py"],
                    "atomic_write_text": ["plant/files.py"]}
