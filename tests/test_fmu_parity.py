"""`--via fmu` against `--via python` in the paper's closed loop: the same torques.

The FMU is driven by the master (cosim/master.py) through fmpy, the plant is PyBullet with
10 substeps per 1 ms step, exactly as `fxsmc run --via fmu`. Because the FMU's C code is
CasADi's own code, compiled without fast-math or FMA contraction, the two paths agree to
the last bit; the assertion is the stated target, <= 1e-12 relative at every step.

Every law and parameter set over the first 5 s of the paper case (the reaching phase, where
the laws switch hardest, and the first seconds of tracking), in the default suite: twelve
closed loops (six FMU, six in process) on two worker processes. The same identity over the
full 20 s, for every law and set and for FMI 3.0 as well, is
`tests/test_fmi3.py::test_every_law_and_set_fmi3_bit_identical` (`-m slow`, run by
`.ci/run`), and the default suite keeps the paper case's 20 s there. `-m slow` adds the
per-step cost benchmark.
"""

from __future__ import annotations

import os
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

from cosim.loop import run_scenario
from cosim.master import CACHE_ENV, FMUController, fmu_controller
from cosim.scenario import Scenario
from tests.fmu_host import support

REL_TOL = 1e-12
PAIRS = [(law, pset) for law in support.LAWS for pset in support.PSETS]


def _compare(args) -> dict:
    law, pset, duration = args
    fmu = run_scenario(Scenario(law=law, params=pset, duration_s=duration, via="fmu"),
                       progress=False)
    py = run_scenario(Scenario(law=law, params=pset, duration_s=duration, via="python"),
                      progress=False)
    a, b = fmu.signals["tau"], py.signals["tau"]
    out = {"law": law, "pset": pset, "status": (fmu.status, py.status),
           "shape": (a.shape, b.shape), "wall_s": (fmu.wall_s, py.wall_s)}
    if a.shape == b.shape:
        scale = np.maximum(np.max(np.abs(b), axis=1), np.finfo(float).tiny)
        out["worst_rel"] = float(np.max(np.max(np.abs(a - b), axis=1) / scale))
        out["max_abs"] = float(np.max(np.abs(a - b)))
        out["signals_equal"] = sorted(k for k in py.signals
                                      if np.array_equal(fmu.signals[k], py.signals[k]))
        out["signals"] = sorted(py.signals)
    return out


def _run_pairs(tmp_path_factory, duration: float) -> dict:
    for law, pset in PAIRS:  # build in this process; the workers find them in the cache
        support.fmu_path(tmp_path_factory, law, pset)
    old = os.environ.get(CACHE_ENV)
    os.environ[CACHE_ENV] = str(support.cache_dir(tmp_path_factory))
    try:
        with ProcessPoolExecutor(max_workers=2) as pool:
            results = list(pool.map(_compare, [(law, pset, duration) for law, pset in PAIRS]))
    finally:
        if old is None:
            del os.environ[CACHE_ENV]
        else:
            os.environ[CACHE_ENV] = old
    for r in results:
        print(f"{r['law']:8s} {r['pset']:10s} {duration:g} s: worst relative torque difference "
              f"{r.get('worst_rel')}, max abs {r.get('max_abs')} N m; wall fmu/python "
              f"{r['wall_s'][0]:.2f}/{r['wall_s'][1]:.2f} s")
    return {(r["law"], r["pset"]): r for r in results}


PARITY_S = 5.0


@pytest.fixture(scope="module")
def parity(tmp_path_factory):
    return _run_pairs(tmp_path_factory, PARITY_S)


def _check(r: dict, steps: int) -> None:
    assert r["status"] == ("completed", "completed")
    assert r["shape"] == ((steps, 3), (steps, 3))
    assert r["worst_rel"] <= REL_TOL
    assert r["signals_equal"] == r["signals"]  # s, a_cmd, observer, ... as well


@pytest.mark.parametrize("law, pset", PAIRS)
def test_fmu_and_python_give_the_same_torques(parity, law, pset):
    _check(parity[(law, pset)], int(round(PARITY_S / 1e-3)))


def test_fmu_controller_follows_the_python_controller_protocol(tmp_path_factory):
    from controllers import build_law
    from plant.robot import TABLE2_ARM
    from plant.urdf import write_urdf

    for law in support.LAWS:
        c = fmu_controller(Scenario(law=law), cache_dir=support.cache_dir(tmp_path_factory))
        try:
            assert isinstance(c, FMUController)
            assert c.diag_names == build_law(law, write_urdf(TABLE2_ARM)).diag_names
            u = support.input_sequence(3, 3)
            for _ in range(2):  # reset twice: the instance is re-initialised, not re-made
                c.reset(u[0, :3], u[0, 3:6])
                tau, diag = c.step(0.0, *np.split(u[1], 5))
                assert tau.shape == (3,) and diag.shape == (len(c.diag_names),)
        finally:
            c.close()
        c.close()  # idempotent


def test_scenario_overrides_reach_the_fmu(tmp_path_factory, monkeypatch):
    kw = dict(law="NFTSMC1", duration_s=0.3, param_overrides={"K1": 7.0},
              uncertainty_scale=0.1)
    monkeypatch.setenv(CACHE_ENV, str(support.cache_dir(tmp_path_factory)))
    a = run_scenario(Scenario(via="fmu", **kw), progress=False)
    b = run_scenario(Scenario(via="python", **kw), progress=False)
    np.testing.assert_array_equal(a.signals["tau"], b.signals["tau"])


@pytest.mark.slow
def test_benchmark_per_step_cost(tmp_path_factory, capsys):
    from fxsmc.bench import bench_step_cost

    with capsys.disabled():
        for law in support.LAWS:
            costs = bench_step_cost(law, cache_dir=support.cache_dir(tmp_path_factory))
            print(f"\n{law}: " + ", ".join(f"{k} {v:.1f} us" for k, v in costs.items()))
