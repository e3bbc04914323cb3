"""Closed-loop runs simulated once per test session and shared by files and xdist workers.

The paper case's 20 s runs cost seconds of CPU each, and several tests need the same one
(tests/test_closed_loop.py's recordings, tests/test_fmi3.py's FMI 2.0 path). `cached_run`
simulates a scenario once into a file cache of the session (conftest.py's `run_cache`: one
directory for every pytest-xdist worker) and hands every caller the same result.

A cached result can never outlive the code that produced it: the file's name holds a hash
of the scenario and of every source file of the packages a run executes (filerules, plant,
controllers, fmus, cosim: their .py, .c, .h) and of this file, so an edit of any of them
names another file; and of the environment (the versions of the libraries that simulate,
Python's, the C compiler's), so a directory kept across an upgrade is not reused. The
cache lives under the session's temporary root, or in the directory FXSMC_TEST_RUN_CACHE
names (.ci/run: one for its pytest runs, so its slow step
reuses the default suite's runs); the key is what makes that safe after an edit.
`filerules.build_once` makes the workers that want one run wait for its one builder.
"""

from __future__ import annotations

import functools
import hashlib
import json
import pickle
from pathlib import Path

from cosim.loop import RunResult, simulate, write_run
from cosim.scenario import Scenario
from filerules import atomic_write_bytes, build_once

REPO = Path(__file__).resolve().parents[1]
RUN_PACKAGES = ("filerules", "plant", "controllers", "fmus", "cosim")
SOURCE_SUFFIXES = (".py", ".c", ".h")


# What else a run's numbers depend on: the libraries that simulate, generate or load the
# law's C, the interpreter, and the compiler that builds the FMUs and the native loop.
RUN_LIBRARIES = ("numpy", "casadi", "pybullet", "pin", "fmpy", "mcap", "scipy")


@functools.cache
def code_key() -> str:
    """`sources_hash(REPO)` with the environment's versions, once per process (the tests
    edit only copies of the code): a cache directory kept across a `pip install -U` or a
    compiler change names other files."""
    return hashlib.sha256((sources_hash(REPO) + environment_text()).encode()).hexdigest()


def environment_text() -> str:
    """The installed versions of RUN_LIBRARIES, the Python version and machine, and the C
    compiler's path and `--version` (the one the FMU builder uses), as one text."""
    import platform
    import subprocess
    import sys

    from cosim.recording.provenance import package_versions
    from fmus.build import FMUBuildError, find_compiler

    try:
        cc = find_compiler()
        cc_version = subprocess.run([cc, "--version"], capture_output=True, text=True,
                                    check=False).stdout.splitlines()[:1]
    except (FMUBuildError, OSError):
        cc, cc_version = "", []
    return json.dumps({"libraries": package_versions(RUN_LIBRARIES),
                       "python": sys.version, "machine": platform.machine(),
                       "cc": [cc, *cc_version]}, sort_keys=True)


def sources_hash(root: Path) -> str:
    """A hash of every source file a closed-loop run executes, and of this file, in the
    checkout `root` (hex)."""
    h = hashlib.sha256()
    files = [root / "tests" / "run_cache.py"]
    for package in RUN_PACKAGES:
        files += sorted(p for p in (root / package).rglob("*")
                        if p.suffix in SOURCE_SUFFIXES and "__pycache__" not in p.parts)
    for path in files:
        h.update(path.relative_to(root).as_posix().encode() + b"\0" + path.read_bytes()
                 + b"\0")
    return h.hexdigest()


def run_key(scenario: Scenario) -> str:
    """The cache name of `scenario`'s run under the current code (hex)."""
    text = json.dumps(scenario.to_dict(), sort_keys=True) + code_key()
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def cached_run(cache: Path, scenario: Scenario) -> RunResult:
    """`simulate(scenario)`, computed once per code state into `cache` (pickled RunResult:
    its arrays come back bit for bit)."""
    def build(path: Path) -> None:
        result = simulate(scenario, progress=False)
        result.wall_s = 0.0  # not a property of the run; keeps the file's bytes reproducible
        atomic_write_bytes(path, pickle.dumps(result, protocol=pickle.HIGHEST_PROTOCOL))

    path = build_once(Path(cache) / f"{run_key(scenario)}.pickle", build)
    result = pickle.loads(path.read_bytes())
    if result.scenario != scenario:  # a hash collision or a hand-placed file: never reuse
        raise RuntimeError(f"{path}: holds {result.scenario}, not {scenario}")
    return result


def cached_recording(cache: Path, scenario: Scenario, host: dict) -> Path:
    """The MCAP recording of `cached_run(cache, scenario)` written with `host` (a file in
    `cache`, written once; read-only for its users)."""
    key = hashlib.sha256((run_key(scenario) + json.dumps(host, sort_keys=True)).encode())
    out = Path(cache) / f"{key.hexdigest()[:32]}.mcap"
    return build_once(out, lambda path: write_run(cached_run(cache, scenario), path, host=host))
