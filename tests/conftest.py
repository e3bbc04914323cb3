"""Shared fixtures: generated URDFs live in a per-session temporary directory."""

from __future__ import annotations

import os
import signal
from collections.abc import Iterator

import pytest

from plant.robot import TABLE2_ARM, generic_arm
from plant.trajectory import PAPER_INITIAL_STATE_RAD as PAPER_Q0  # noqa: F401  (for the tests)
from plant.urdf import write_urdf, write_urdf_file
from tests.file_modes import UMASK

# A shell without job control starts background commands with SIGINT ignored, and children
# inherit an ignored signal: the tests that interrupt a run with SIGINT would then see it
# shrugged off. Give the tests and what they start the default disposition back.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture(scope="session")
def arm3_urdf(tmp_path_factory):
    return write_urdf_file(TABLE2_ARM, tmp_path_factory.mktemp("robot") / "arm3.urdf")


@pytest.fixture(scope="session")
def arm3_urdf_text():
    return write_urdf(TABLE2_ARM)


@pytest.fixture(scope="session")
def arm6_urdf(tmp_path_factory):
    return write_urdf_file(generic_arm(6), tmp_path_factory.mktemp("robot6") / "arm6.urdf")


def _private_dir(variable: str, directory) -> Iterator[None]:
    """Point the environment variable at `directory` for the session, then restore it."""
    old = os.environ.get(variable)
    os.environ[variable] = str(directory)
    yield
    if old is None:
        os.environ.pop(variable, None)
    else:
        os.environ[variable] = old


def _shared_cache(tmp_path_factory, name: str):
    """A cache directory of this test session. Under pytest-xdist every worker has its own
    temporary directory below one per-run root: the caches live in that root, so the
    workers share them and an FMU or the native loop is built once per run, not once per
    worker (`filerules.build_once` makes the others wait for the first builder)."""
    if os.environ.get("PYTEST_XDIST_WORKER"):
        root = tmp_path_factory.getbasetemp().parent / name
        root.mkdir(exist_ok=True)
        return root
    return tmp_path_factory.mktemp(name)


@pytest.fixture(scope="session", autouse=True)
def _native_cache(tmp_path_factory):
    """The native plant loop is compiled into a per-session cache, not into the repository."""
    yield from _private_dir("FXSMC_NATIVE_CACHE", _shared_cache(tmp_path_factory, "native_cache"))


@pytest.fixture(scope="session", autouse=True)
def _fmu_cache(tmp_path_factory):
    """FMUs built by the tests go to a per-session cache, not into the repository."""
    yield from _private_dir("FXSMC_FMU_CACHE", _shared_cache(tmp_path_factory, "fmu_cache"))


@pytest.fixture(scope="session", autouse=True)
def _dry_runs(tmp_path_factory):
    """The session's Snakemake dry runs (tests/workflow_plan.py), one directory for every
    worker: a dry run several tests make is planned once."""
    from tests.workflow_plan import CACHE_ENV

    yield from _private_dir(CACHE_ENV, _shared_cache(tmp_path_factory, "dry_runs"))


@pytest.fixture(scope="session")
def run_cache(tmp_path_factory):
    """The session's closed-loop runs (tests/run_cache.py), one directory for every worker;
    FXSMC_TEST_RUN_CACHE names one shared by several sessions (keyed on the code)."""
    given = os.environ.get("FXSMC_TEST_RUN_CACHE")
    if given:
        from pathlib import Path

        Path(given).mkdir(parents=True, exist_ok=True)
        return Path(given)
    return _shared_cache(tmp_path_factory, "run_cache")


@pytest.fixture
def umask():
    """The process's umask set to tests/file_modes.py's UMASK for one test, then restored."""
    old = os.umask(UMASK)
    try:
        yield UMASK
    finally:
        os.umask(old)


@pytest.fixture(scope="session")
def tiny_recording(tmp_path_factory):
    """A 0.02 s recording of `fxsmc run` (the reference plant, in process): for the tests
    of commands that read one (export, its outputs' checks)."""
    from fxsmc.cli import main

    out = tmp_path_factory.mktemp("rec") / "run.mcap"
    assert main(["run", "--via", "python", "--plant", "reference", "--duration", "0.02",
                 "--no-progress", "--out", str(out)]) == 0
    return out
