"""The FMU cache (`cosim.master.cached_fmu`) never serves a stale law (issue 20, item 1).

The key hashes the FMU's generated files (the law's CasADi C, our tables and glue, the FMI
headers, modelDescription.xml), the flags and the compiler. The test edits the sliding
surface of NFTSMC2 in a temporary copy of the packages (never in the repository), runs
`fxsmc run --via fmu` and `--via python` there with the cache of the unedited law, and
requires a new build whose torques are the edited law's, bit for bit, as in
tests/test_fmu_parity.py.
"""

from __future__ import annotations

import dataclasses
import os
import resource
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from controllers import named_params
from cosim import master
from cosim.loop import run_scenario
from cosim.master import CACHE_ENV, cached_fmu, fmu_cache_key, fmu_for_scenario
from cosim.recording import read_run
from cosim.scenario import Scenario
from plant.native import CACHE_ENV as NATIVE_CACHE_ENV
from tests.fmu_host import support

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("controllers", "cosim", "filerules", "fmus", "fxsmc", "plant", "reports")
SURFACE = 'return de + a * e + b * sig(e, p["omega2"])'
EDITED = 'return de + 2.5 * a * e + b * sig(e, p["omega2"])'  # a steeper linear term
DURATION_S = 0.5


def _copy_packages(dest: Path) -> Path:
    for pkg in PACKAGES:
        shutil.copytree(ROOT / pkg, dest / pkg,
                        ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    shutil.copyfile(ROOT / "pyproject.toml", dest / "pyproject.toml")
    return dest


def _fxsmc(copy: Path, env: dict, *args: str) -> subprocess.CompletedProcess:
    """`fxsmc` from the copy: its packages come first on sys.path (before the editable
    install of the repository, which site-packages appends)."""
    return subprocess.run([sys.executable, "-m", "fxsmc.cli", *args], cwd=copy, env=env,
                          capture_output=True, text=True, timeout=600)


def _fmus(cache: Path) -> list[Path]:
    return sorted(cache.glob("*/NFTSMC2.fmu"))


def test_an_edited_law_is_rebuilt_and_runs_as_the_edited_python(tmp_path, tmp_path_factory):
    cache = tmp_path / "cache"
    scenario = Scenario(law="NFTSMC2", duration_s=DURATION_S)
    old_fmu = fmu_for_scenario(scenario, cache_dir=cache)  # the unedited law, cached
    assert _fmus(cache) == [old_fmu]

    copy = _copy_packages(tmp_path / "copy")
    law = copy / "controllers" / "nftsmc2.py"
    text = law.read_text(encoding="utf-8")
    assert text.count(SURFACE) == 1, "the surface line of controllers/nftsmc2.py moved"
    law.write_text(text.replace(SURFACE, EDITED), encoding="utf-8")

    env = dict(os.environ, PYTHONPATH=str(copy), **{CACHE_ENV: str(cache)})
    env[NATIVE_CACHE_ENV] = str(support.cache_dir(tmp_path_factory) / "native")
    where = subprocess.run([sys.executable, "-c", "import controllers.nftsmc2 as m; "
                            "print(m.__file__)"], cwd=copy, env=env, capture_output=True,
                           text=True, check=True).stdout.strip()
    assert Path(where) == law, f"the copy's law is not the one imported: {where}"

    runs = {}
    for via in ("fmu", "python"):
        out = tmp_path / f"{via}.mcap"
        proc = _fxsmc(copy, env, "run", "--law", "NFTSMC2", "--via", via, "--duration",
                      str(DURATION_S), "--no-progress", "--out", str(out))
        assert proc.returncode == 0, proc.stderr
        runs[via] = read_run(out)["/control"].filter(like="tau[").to_numpy()

    # (a) a cache miss: the edited law's FMU is a second entry beside the unedited one
    fmus = _fmus(cache)
    assert len(fmus) == 2 and old_fmu in fmus, [str(p) for p in fmus]
    # (b) its torques are the edited Python law's, bit for bit
    assert runs["fmu"].shape == runs["python"].shape
    assert np.array_equal(runs["fmu"], runs["python"])
    # and the edit matters: the unedited law's torques are far from these
    before = run_scenario(dataclasses.replace(scenario, via="python"),
                          progress=False).signals["tau"]
    assert before.shape == runs["python"].shape
    assert np.max(np.abs(before - runs["python"])) > 1.0


def test_key_covers_the_glue_and_is_stable(tmp_path, monkeypatch):
    """Same inputs, same key (also across the per-process memo); a changed glue file or
    parameter value, another key."""
    urdf = support.urdf_text(3)
    params = named_params("NFTSMC1", "paper", n_dof=3)
    key = fmu_cache_key("NFTSMC1", urdf, params, 9.81)
    assert key == fmu_cache_key("NFTSMC1", urdf, params, 9.81)
    assert key != fmu_cache_key("NFTSMC1", urdf, dataclasses.replace(params, K1=7.0), 9.81)
    assert key != fmu_cache_key("NFTSMC1", urdf, params, 9.80)

    from fmus import codegen

    glue = tmp_path / "c"
    shutil.copytree(codegen.GLUE_DIR, glue)
    (glue / "fxsmc_core.c").write_text((glue / "fxsmc_core.c").read_text() + "\n/* edit */\n")
    monkeypatch.setattr(codegen, "GLUE_DIR", glue)
    import fmus.build as build

    monkeypatch.setattr(build, "GLUE_DIR", glue)
    assert fmu_cache_key("NFTSMC1", urdf, params, 9.81) != key


def test_a_cache_hit_costs_a_fraction_of_a_build(tmp_path):
    """The key is generated C, not compiled C: measured in CPU time (this process's and the
    compiler's), a hit that builds the law's CasADi functions anew (no per-process memo, no
    `controllers.build_law` cache) costs well under half a build; with the memo, almost
    nothing."""
    import controllers

    urdf = support.urdf_text(3)
    params = named_params("NFTSMC2", "paper", n_dof=3)
    cached_fmu("NFTSMC2", urdf, params, cache_dir=tmp_path / "warm")  # imports, first use

    def cpu() -> float:
        me = resource.getrusage(resource.RUSAGE_SELF)
        kids = resource.getrusage(resource.RUSAGE_CHILDREN)
        return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime

    t0 = cpu()
    cached_fmu("NFTSMC2", urdf, params, cache_dir=tmp_path / "cold")  # a miss: a build
    build_s = cpu() - t0
    master._KEYS.clear()
    controllers._build.cache_clear()
    t0, w0 = cpu(), time.perf_counter()
    cached_fmu("NFTSMC2", urdf, params, cache_dir=tmp_path / "cold")  # a hit, no memo
    hit_s, hit_wall = cpu() - t0, time.perf_counter() - w0
    t0 = cpu()
    cached_fmu("NFTSMC2", urdf, params, cache_dir=tmp_path / "cold")  # a hit, memo
    memo_s = cpu() - t0
    print(f"\nbuild {build_s:.3f} s CPU; hit {hit_s:.3f} s CPU ({hit_wall:.3f} s wall); "
          f"hit with the memo {memo_s * 1e3:.2f} ms CPU")
    assert hit_s < 0.5 * build_s
    assert memo_s < 0.05 * build_s
