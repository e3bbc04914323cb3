"""`fxsmc fmu validate`'s "no Python needed" check on an FMU that runs only inside Python.

A Python-hosted FMU (here one made with pythonfmu) links no libpython: its binary leaves the
Python C API undefined and takes it from the process that loads it, so `ldd` shows nothing
of Python. The check must still flag it (from the binary's undefined symbols), and pass
ours, whose binaries need the C library and libm only.
"""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from fmus.validate import python_symbols
from tests.fmu_host import support

REPO = Path(__file__).resolve().parents[1]

SLAVE = '''\
from pythonfmu import Fmi2Causality, Fmi2Slave, Real


class Gain(Fmi2Slave):
    """y = 2 u: the smallest co-simulation FMU with an input and an output."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.y = 0.0
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        self.y = 2.0 * self.u
        return True
'''


@pytest.fixture(scope="module")
def python_fmu(tmp_path_factory) -> Path:
    pytest.importorskip("pythonfmu")  # a test dependency (pyproject's test extra)
    root = tmp_path_factory.mktemp("pythonfmu")
    (root / "gain.py").write_text(SLAVE, encoding="utf-8")
    proc = subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", "gain.py",
                           "-d", str(root / "out")], cwd=root, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    (fmu,) = (root / "out").glob("*.fmu")
    return fmu


def _validate(path: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "fxsmc.cli", "fmu", "validate", str(path)],
                          capture_output=True, text=True, cwd=REPO)


def _check_block(text: str) -> list[str]:
    """The lines of the "no Python needed" check in a validation report."""
    lines = text.splitlines()
    (k,) = [i for i, ln in enumerate(lines) if "no Python needed" in ln]
    out = [lines[k]]
    out += [ln for ln in lines[k + 1:] if ln.startswith("         - ")][:1] \
        if lines[k].lstrip().startswith("[FAIL]") else []
    return out


def test_python_hosted_fmu_is_flagged(python_fmu, tmp_path):
    with zipfile.ZipFile(python_fmu) as zf:
        libs = [n for n in zf.namelist() if n.startswith("binaries/linux64/")
                and n.endswith(".so")]
        zf.extractall(tmp_path)
    assert libs, "pythonfmu ships a linux64 binary"
    # the premise of the check: ldd shows no libpython, yet the binary needs Python's API
    ldd = subprocess.run(["ldd", str(tmp_path / libs[0])], capture_output=True, text=True)
    assert "python" not in ldd.stdout.lower()
    symbols, how = python_symbols(tmp_path / libs[0])
    assert symbols, how
    r = _validate(python_fmu)
    assert r.returncode == 2, r.stdout + r.stderr
    block = _check_block(r.stdout)
    print("\n".join(block))
    assert block[0].lstrip().startswith("[FAIL] no Python needed")
    assert "symbols of the Python C API" in block[1] and symbols[0] in block[1]


def test_our_fmu_passes_the_check(tmp_path_factory):
    path = support.fmu_path(tmp_path_factory, "FxNTSMC")
    r = _validate(path)
    assert r.returncode == 0, r.stdout + r.stderr
    block = _check_block(r.stdout)
    assert block[0].lstrip().startswith("[ok]   no Python needed"), block
    assert "no undefined Py* symbols" in block[0]
