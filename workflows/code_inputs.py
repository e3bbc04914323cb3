"""The project code each workflow rule runs, as that rule's `code` input.

Snakemake's own code trigger sees only a rule's script (workflows/scripts/<name>.py), and
the script is one call of a step function; the code that makes the results lives in the
packages the step imports. Editing any of it must rerun the rule, and editing code the
rule never reaches must not. So a rule's code inputs are derived, not listed by hand:

1. the script's imports (`from reports.steps import metrics_step`);
2. of the step's own module, the imports at module level plus those inside the step
   function and the module's functions and classes it names (the step modules hold one
   function per rule, so the whole module would tie every rule to every other rule's code);
3. from there, the closure over the project's own modules: every import of a module,
   lazy ones inside functions included (a lazy import still runs when the rule runs), and
   the `__init__.py` of every package on a module's dotted path;
4. the non-Python sources a reached module names (a string constant equal to a sibling
   file's name, e.g. "_native_plant.c", or to a folder beside it, e.g. "templates"), of
   the kinds SOURCE_SUFFIXES, and the files those C sources `#include "..."`;
5. a project module named by its dotted name in a string constant of a reached module
   (`module = "controllers.fxntsmc"`, loaded with importlib by the law registry), as if
   it were imported.

Everything is static (ast, nothing is imported) and computed once per workflow load:
`CodeIndex(root)` parses each project module at most once (a few tens of ms in all).
"""

from __future__ import annotations

import ast
import re
from functools import cache
from pathlib import Path

SOURCE_SUFFIXES = (".c", ".h", ".j2")
_INCLUDE = re.compile(r'^\s*#\s*include\s+"([^"]+)"', re.MULTILINE)


class CodeIndex:
    """The project's packages under `root` (top-level folders with an `__init__.py`)."""

    def __init__(self, root: str | Path):
        self.root = Path(root).resolve()
        self.modules: dict[str, Path] = {}  # dotted name -> file
        for init in sorted(self.root.glob("*/__init__.py")):
            pkg = init.parent
            for path in sorted(pkg.rglob("*.py")):
                rel = path.relative_to(self.root).with_suffix("")
                parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
                if all(p.isidentifier() for p in parts):
                    self.modules[".".join(parts)] = path
        self.packages = {name.split(".")[0] for name in self.modules}
        self._tree = cache(self._parse)
        self._closure: dict[str, frozenset[Path]] = {}
        self._deps_cache: dict[str, tuple[set[str], set[Path]]] = {}
        self._scripts: dict[str, list[str]] = {}

    def _parse(self, module: str) -> ast.Module:
        return ast.parse(self.modules[module].read_text(encoding="utf-8"))

    # -- imports ---------------------------------------------------------------------------
    def _resolve(self, node: ast.Import | ast.ImportFrom, module: str) -> set[str]:
        """The project modules one import statement loads (with their parent packages)."""
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        else:
            base = node.module or ""
            if node.level and module not in self.modules:
                return set()  # a relative import outside the packages (a script): none
            if node.level:  # relative: from the importing module's package
                is_pkg = self.modules[module].name == "__init__.py"
                parent = module.split(".")[: len(module.split(".")) - node.level + is_pkg]
                base = ".".join([*parent, base] if base else parent)
            # `from a import b` loads a.b when b is a module, else a (b is an attribute)
            names = [f"{base}.{a.name}" if f"{base}.{a.name}" in self.modules else base
                     for a in node.names]
        out = set()
        for name in names:
            if name.split(".")[0] not in self.packages:
                continue  # not ours: a library
            parts = name.split(".")
            out |= {".".join(parts[:i]) for i in range(1, len(parts) + 1)
                    if ".".join(parts[:i]) in self.modules}
        return out

    def _imports_in(self, nodes, module: str) -> set[str]:
        out = set()
        for top in nodes:
            for node in ast.walk(top):
                if isinstance(node, ast.Import | ast.ImportFrom):
                    out |= self._resolve(node, module)
        return out

    def _data_files(self, module: str, consts: set[str]) -> set[Path]:
        """Non-Python sources the module names in its string constants `consts` (see the
        module docstring, point 4)."""
        here = self.modules[module].parent
        out = set()
        for path in here.rglob("*"):
            if path.suffix in SOURCE_SUFFIXES and path.is_file():
                rel = path.relative_to(here)
                if rel.name in consts or rel.parts[0] in consts:
                    out.add(path)
        todo = [p for p in out if p.suffix in (".c", ".h")]
        while todo:  # C sources pull in what they include from beside them
            src = todo.pop()
            for name in _INCLUDE.findall(src.read_text(encoding="utf-8", errors="replace")):
                dep = (src.parent / name).resolve()
                if dep.is_file() and dep not in out:
                    out.add(dep)
                    todo.append(dep)
        return out

    def _deps(self, module: str) -> tuple[set[str], set[Path]]:
        """The project modules `module` imports anywhere in it, and the sources it names."""
        if module not in self._deps_cache:
            imports, consts = set(), set()
            for node in ast.walk(self._tree(module)):  # one pass: this is most of the cost
                if isinstance(node, ast.Import | ast.ImportFrom):
                    imports |= self._resolve(node, module)
                elif isinstance(node, ast.Constant) and isinstance(node.value, str):
                    consts.add(node.value)
            for name in consts:  # point 5: a module loaded by its name (importlib)
                if "." in name and name in self.modules:
                    parts = name.split(".")
                    imports |= {".".join(parts[:i]) for i in range(1, len(parts) + 1)
                                if ".".join(parts[:i]) in self.modules}
            self._deps_cache[module] = (imports, self._data_files(module, consts))
        return self._deps_cache[module]

    def module_closure(self, module: str) -> frozenset[Path]:
        """Files of `module` and of everything it imports, transitively."""
        if module in self._closure:
            return self._closure[module]
        seen, todo, files = set(), [module], set()
        while todo:
            mod = todo.pop()
            if mod in seen:
                continue
            seen.add(mod)
            imports, data = self._deps(mod)
            files.add(self.modules[mod])
            files |= data
            todo += imports - seen
        self._closure[module] = frozenset(files)
        return self._closure[module]

    def entry_closure(self, module: str, names: list[str]) -> frozenset[Path]:
        """What calling `module.<name>` for each name runs (point 2 of the docstring)."""
        tree = self._tree(module)
        defs = {n.name: n for n in tree.body
                if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef)}
        files = {self.modules[module]} | self._deps(module)[1]
        for name in [n for n in names if n not in defs]:
            sub = f"{module}.{name}"  # a submodule, else a re-export or a variable: all of it
            files |= self.module_closure(sub if sub in self.modules else module)
        used, todo = set(), [n for n in names if n in defs]
        while todo:  # the step and the module's own functions it names
            name = todo.pop()
            if name in used:
                continue
            used.add(name)
            todo += [n.id for n in ast.walk(defs[name])
                     if isinstance(n, ast.Name) and n.id in defs and n.id not in used]
        # every module-level statement runs on import, used by the step or not
        top = [n for n in tree.body if not isinstance(
            n, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef)]
        mods = self._imports_in(top + [defs[n] for n in used], module)
        parents = self._resolve(ast.Import(names=[ast.alias(module)]), module)
        for mod in (mods | parents) - {module}:
            files |= self.module_closure(mod)
        return frozenset(files)

    def script_code(self, script: str | Path) -> list[str]:
        """The code inputs of a rule whose `script:` is `script`: sorted absolute paths."""
        key = str(Path(script).resolve())
        if key not in self._scripts:  # a rule's input function asks once per job
            self._scripts[key] = self._script_code(key)
        return list(self._scripts[key])

    def _script_code(self, script: str) -> list[str]:
        tree = ast.parse(Path(script).read_text(encoding="utf-8"))
        files: set[Path] = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module in self.modules:
                files |= self.entry_closure(node.module, [a.name for a in node.names])
            elif isinstance(node, ast.Import | ast.ImportFrom):
                for mod in self._resolve(node, "__main__"):
                    files |= self.module_closure(mod)
        return sorted(str(p) for p in files)
