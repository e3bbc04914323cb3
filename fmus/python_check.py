"""Whether an FMU's binary needs Python: `ldd` (no libpython) and `nm -D` (no undefined
symbol of the Python C API), for fmus.validate's check "no Python needed"."""

from __future__ import annotations

import platform
import re
import shutil
import subprocess
from pathlib import Path

# A Python-hosted FMU (pythonfmu and the like) links no libpython: it leaves the Python C
# API's symbols undefined and takes them from the process that loads it, so it runs only
# inside a Python host. Its undefined dynamic symbols give it away.
_PYTHON_SYMBOL = re.compile(r"^_?Py[A-Z_]")


def python_symbols(lib: Path) -> tuple[list[str] | None, str]:
    """(undefined dynamic symbols of `lib` from the Python C API, how they were read).

    None (and the reason) when no tool to list them is on PATH.
    """
    nm = shutil.which("nm")
    if nm is None:
        return None, "nm not available"
    out = subprocess.run([nm, "-D", "--undefined-only", str(lib)], capture_output=True,
                         text=True)
    if out.returncode != 0:
        return None, f"nm -D failed: {(out.stderr or out.stdout).strip()}"
    names = [ln.split()[-1].partition("@")[0] for ln in out.stdout.splitlines() if ln.strip()]
    return sorted({n for n in names if _PYTHON_SYMBOL.match(n)}), "nm -D --undefined-only"


def _tool_reason(text: str, lib: Path) -> str:
    """A tool's complaint about `lib` in one line, without the temporary path and the
    tool's own name ("/usr/bin/nm: /tmp/x/a.so: file format not recognized" ->
    "file format not recognized")."""
    line = next((ln.strip() for ln in text.splitlines() if ln.strip()), "failed")
    line = line.replace(f"{lib}:", "").replace(str(lib), lib.name)
    return re.sub(r"^\S*/?(ldd|nm):\s*", "", line).strip() or "failed"


def no_python_check(lib: Path) -> tuple[list[str], str, bool]:
    """fmus.validate's check "no Python needed" of the shared library `lib`: (problems,
    note, skipped). A tool that ran and could not read the binary is a problem ("could not
    check: ..."), not a pass; no tool at all to look with is a skip."""
    problems: list[str] = []
    ldd = shutil.which("ldd")
    notes: list[str] = []
    failed: list[str] = []  # a tool that ran and could not read the binary
    ran_ldd = platform.system() == "Linux" and ldd is not None
    if not ran_ldd:
        notes.append("ldd not available")
    else:
        out = subprocess.run([ldd, str(lib)], capture_output=True, text=True)
        text = out.stdout + out.stderr
        deps = [ln.split()[0] for ln in out.stdout.splitlines() if ln.strip()]
        if out.returncode != 0:  # the tool ran and could not read the binary: not a pass
            failed.append(f"ldd: {_tool_reason(text, lib)}")
        else:
            if "python" in text.lower():
                problems.append(f"the binary links Python: {text.strip()}")
            if "not found" in text:
                problems.append(f"unresolved libraries: {text.strip()}")
            notes.append("ldd: " + ", ".join(deps))
    symbols, how = python_symbols(lib)
    if symbols is None and how.startswith("nm -D failed"):
        failed.append(f"nm -D: {_tool_reason(how.partition(': ')[2], lib)}")
    elif symbols is None:
        notes.append(how)
    elif symbols:
        shown = ", ".join(symbols[:8]) + (f" and {len(symbols) - 8} more" if len(symbols) > 8
                                           else "")
        problems.append(f"the binary needs {len(symbols)} symbols of the Python C API from "
                          f"its host ({shown}): it runs only inside a Python process")
    else:
        notes.append("no undefined Py* symbols")
    if failed:
        problems.append("could not check: " + "; ".join(failed))
    return problems, "; ".join(notes), not ran_ldd and symbols is None and not failed
