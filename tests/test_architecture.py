"""The one-way layering of ARCHITECTURE.md, checked on the source text of every module.

Layers, bottom to top (a module may import its own package and the packages of lower
layers, nothing else):

    0  filerules            (the file rules: atomic outputs, caches, log lines)
    1  plant, controllers   (side by side: neither imports the other)
    2  fmus
    3  cosim
    4  reports
    5  fxsmc                (the command line and the workflow's step functions)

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
LAYERS = {"filerules": 0, "plant": 1, "controllers": 1, "fmus": 2, "cosim": 3, "reports": 4,
          "fxsmc": 5}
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
    ("filerules", "from plant.robot import ROBOT\n", "upward"),
    ("plant", "from filerules import atomic_write_text\nimport reports.figures\n", "upward"),
])
def test_an_upward_import_is_caught(package, source, expected):
    found = violations(package, "synthetic.py", source)
    assert len(found) == 1 and expected in found[0], found


@pytest.mark.parametrize("package, source", [
    ("fxsmc", "from reports.metrics import metrics_from_mcap\nimport cosim.loop\n"),
    ("reports", "from cosim.recording import read_run\nfrom filerules import append_log\n"),
    ("fmus", "from controllers import build_law\nfrom filerules import atomic_output\n"),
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


def test_step_modules_are_named_for_what_they_do_once():
    """A workflow step module (`*_step.py`, `*_steps.py`) has a name no other package uses:
    `reports/monte_carlo_steps.py` (the tables and figures) and `fxsmc/monte_carlo_steps.py`
    (one sample simulated) once shared a name across two layers."""
    homes = {}
    for _pkg, path in project_modules():
        if path.stem.endswith(("_step", "_steps")):
            homes.setdefault(path.name, []).append(str(path.relative_to(REPO)))
    assert homes and not {n: h for n, h in homes.items() if len(h) > 1}, homes


def test_the_file_rules_are_a_package_of_their_own():
    """The file rules are no physics: they live in the bottom package, not in plant/."""
    assert not (REPO / "plant" / "files.py").exists()
    for _pkg, path in project_modules():
        for _line, name in imported_modules(path.read_text()):
            assert name != "plant.files", path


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
    home = ["filerules/__init__.py"]
    assert defs == {"append_log": home, "atomic_write_bytes": home, "atomic_write_text": home}


@pytest.mark.parametrize("name, home", [
    ("PAPER_DURATION_S", "plant/trajectory.py"),
    ("PAPER_STEP_S", "plant/trajectory.py"),
    ("DEFAULT_SUBSTEPS", "plant/trajectory.py"),
    ("MAX_VELOCITY_RPS", "plant/robot.py"),
    ("DET_REL_TOL", "plant/kinematics.py"),
])
def test_one_source_per_default(name, home):
    assert _assignments(name) == [home]


# A default restated as a literal: a name for the experiment's span, step or substeps, or for
# the velocity bound, bound to a number (module constant, class field, dataclass default or
# a function's keyword default).
_RESTATED = {
    "plant/trajectory.py": re.compile(r"(duration|stop|stop_time|step|h|substeps)(_s)?", re.I),
    "plant/robot.py": re.compile(r".*(max_velocity|dq_max).*", re.I),
}


def restated_defaults(source: str, where: str) -> list[str]:
    """`where:line name = <number>` for each binding in `source` (module or class level) of
    a name that `_RESTATED` reserves for another module."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            a = node.args
            positional = a.posonlyargs + a.args
            pairs = list(zip(positional[len(positional) - len(a.defaults):], a.defaults,
                             strict=True))
            pairs += [(arg, d) for arg, d in zip(a.kwonlyargs, a.kw_defaults, strict=True)
                      if d is not None]
            found += _restated(where, node.lineno, [(arg.arg, d) for arg, d in pairs])
            continue
        if not isinstance(node, ast.Module | ast.ClassDef):
            continue
        for stmt in node.body:
            if isinstance(stmt, ast.Assign):
                targets, value = stmt.targets, stmt.value
            elif isinstance(stmt, ast.AnnAssign) and stmt.value is not None:
                targets, value = [stmt.target], stmt.value
            else:
                continue
            found += _restated(where, stmt.lineno,
                               [(t.id, value) for t in targets if isinstance(t, ast.Name)])
    return found


def _restated(where: str, line: int, bindings) -> list[str]:
    out = []
    for name, value in bindings:
        # 0 is a placeholder (a result record before it is filled), not a default; an
        # integer 1 is "one" (a plant's single step per call); a bool is a switch
        if not (isinstance(value, ast.Constant) and isinstance(value.value, int | float)
                and not isinstance(value.value, bool) and value.value != 0
                and not (type(value.value) is int and value.value == 1)):
            continue
        bare = re.sub(r"^(default|paper)_", "", name, flags=re.I)
        for home, pattern in _RESTATED.items():
            if home != where and pattern.fullmatch(bare):
                out.append(f"{where}:{line} {name} = {value.value!r}")
    return out


def test_no_module_restates_the_experiments_defaults():
    """20 s, 1 ms and 1e3 rad/s are written in plant/ once; every other module reads them."""
    found = []
    for _pkg, path in project_modules():
        found += restated_defaults(path.read_text(), str(path.relative_to(REPO)))
    assert found == []


def test_a_restated_default_is_caught():
    src = ("DEFAULT_STOP_S = 20.0\n"
           "class Spec:\n    step_s: float = 1e-3\n    dq_max_rps: float = 1e3\n"
           "GRID_S = 1e-3\nstop_time_s = 0.0\n"
           "def f(n, duration_s: float = 20.0, h=1e-3, *, substeps=10, dt=1e-3, quiet=True):\n"
           "    pass\n"
           "def g(substeps=1, step_s=1.0):\n"
           "    pass\n")
    assert restated_defaults(src, "fmus/x.py") == [
        "fmus/x.py:1 DEFAULT_STOP_S = 20.0", "fmus/x.py:3 step_s = 0.001",
        "fmus/x.py:4 dq_max_rps = 1000.0", "fmus/x.py:7 duration_s = 20.0",
        "fmus/x.py:7 h = 0.001", "fmus/x.py:7 substeps = 10", "fmus/x.py:9 step_s = 1.0"]


# `fxsmc run`'s flag -> the Scenario field it sets
CLI_FIELDS = {"--law": "law", "--params": "params", "--ik-branch": "ik_branch",
              "--scale": "uncertainty_scale", "--disturbance-scale": "disturbance_scale",
              "--duration": "duration_s", "--step": "step_s", "--substeps": "substeps",
              "--plant": "plant", "--via": "via"}


def test_the_clis_run_defaults_are_read_from_scenario():
    """The defaults of `fxsmc run` equal Scenario's, and none is written as a literal in
    fxsmc/cli.py (a literal equal today would drift the day Scenario changes)."""
    import dataclasses

    from cosim.scenario import Scenario
    from fxsmc.cli import build_parser

    run = next(a for a in build_parser()._subparsers._group_actions[0].choices.items()
               if a[0] == "run")[1]
    defaults = {f.name: f.default for f in dataclasses.fields(Scenario)}
    by_flag = {a.option_strings[0]: a for a in run._actions if a.option_strings}
    for flag, name in CLI_FIELDS.items():
        assert by_flag[flag].default == defaults[name], flag
    literal = []
    for node in ast.walk(ast.parse((REPO / "fxsmc/cli.py").read_text())):
        if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
                and node.func.attr == "add_argument" and node.args
                and isinstance(node.args[0], ast.Constant) and node.args[0].value in CLI_FIELDS):
            for kw in node.keywords:
                if kw.arg == "default" and isinstance(kw.value, ast.Constant):
                    literal.append(f"{node.args[0].value} default={kw.value.value!r}")
    assert literal == []
