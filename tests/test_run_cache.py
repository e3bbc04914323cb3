"""tests/run_cache.py: a cached run is the run, and an edit of the code names another file."""

from __future__ import annotations

import pickle
import shutil

import numpy as np
import pytest

from cosim.loop import simulate
from cosim.scenario import Scenario
from tests import run_cache
from tests.run_cache import REPO, RUN_PACKAGES, cached_run, code_key, run_key, sources_hash


def _copy(dest):
    for package in RUN_PACKAGES:
        shutil.copytree(REPO / package, dest / package,
                        ignore=shutil.ignore_patterns("__pycache__", "*.so", "*.fmu"))
    (dest / "tests").mkdir()
    shutil.copyfile(REPO / "tests" / "run_cache.py", dest / "tests" / "run_cache.py")
    return dest


@pytest.mark.parametrize("rel", ["plant/_native_plant.c", "cosim/loop.py",
                                 "controllers/nftsmc2.py", "fmus/c/fxsmc_core.c",
                                 "filerules/__init__.py", "tests/run_cache.py"])
def test_an_edit_of_a_file_a_run_executes_changes_the_key(tmp_path, rel):
    copy = _copy(tmp_path / "copy")
    assert sources_hash(copy) == sources_hash(REPO)
    with open(copy / rel, "a") as fh:
        fh.write("\n")
    assert sources_hash(copy) != sources_hash(REPO)


def test_another_library_version_or_compiler_changes_the_key(monkeypatch):
    """A cache directory kept across `pip install -U` or a compiler change is not reused."""
    import json

    base = run_cache.environment_text()
    env = json.loads(base)
    assert env["libraries"]["casadi"] != "not installed" and env["cc"][0], env
    key = code_key()
    for change in ({"libraries": {**env["libraries"], "casadi": "0.0"}},
                   {"cc": ["/usr/bin/clang", "clang 99"]}, {"python": "3.99"}):
        monkeypatch.setattr(run_cache, "environment_text",
                            lambda c=change: json.dumps({**env, **c}, sort_keys=True))
        run_cache.code_key.cache_clear()
        assert code_key() != key, change
    monkeypatch.setattr(run_cache, "environment_text", lambda: base)
    run_cache.code_key.cache_clear()
    assert code_key() == key
    run_cache.code_key.cache_clear()


def test_the_cached_run_is_the_run_and_is_simulated_once(tmp_path, monkeypatch):
    scenario = Scenario(law="NFTSMC1", duration_s=0.05, via="python")
    first = cached_run(tmp_path, scenario)
    fresh = simulate(scenario, progress=False)
    assert first.status == fresh.status and np.array_equal(first.t, fresh.t)
    assert sorted(first.signals) == sorted(fresh.signals)
    for k in fresh.signals:
        assert np.array_equal(first.signals[k], fresh.signals[k]), k

    def no_simulation(*args, **kwargs):
        raise AssertionError("simulated again")

    monkeypatch.setattr(run_cache, "simulate", no_simulation)
    again = cached_run(tmp_path, scenario)
    assert np.array_equal(again.signals["tau"], fresh.signals["tau"])
    other = Scenario(law="NFTSMC2", duration_s=0.05, via="python")
    assert run_key(other) != run_key(scenario)
    with pytest.raises(AssertionError, match="simulated again"):
        cached_run(tmp_path, other)


def test_a_file_holding_another_scenario_is_never_reused(tmp_path):
    scenario = Scenario(law="NFTSMC1", duration_s=0.05, via="python")
    other = cached_run(tmp_path, Scenario(law="NFTSMC2", duration_s=0.05, via="python"))
    (tmp_path / f"{run_key(scenario)}.pickle").write_bytes(pickle.dumps(other))
    with pytest.raises(RuntimeError, match="not Scenario"):
        cached_run(tmp_path, scenario)
