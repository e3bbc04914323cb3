"""Our .ssp in a master we did not write: libcosim (Open Simulation Platform, via libcosimpy).

OMSimulator is not installable here (its PyPI package downloads its binaries from the
OpenModelica build server at install time; Debian has no package). libcosim is a C++
co-simulation library whose PyPI wheel carries its binary; it loads SSP 1.0 archives itself.
"""

from __future__ import annotations

import numpy as np
import pytest

from cosim.system_run import run_ssp
from fmus.system.model import resolve
from fmus.system.ssp import write_ssp
from tests.test_system import _spec, law_fmus  # noqa: F401 - the fixture

libcosim = pytest.importorskip("libcosimpy")


def test_libcosim_loads_and_runs_our_ssp_unchanged_and_agrees_with_fmpy(law_fmus,  # noqa: F811
                                                                         tmp_path):
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimObserver import CosimObserver

    system = resolve(_spec(law_fmus, stop=0.02))
    ssp = write_ssp(system, tmp_path / "Test.ssp")
    ex = CosimExecution.from_ssp_file(ssp_path=str(ssp), step_size=1_000_000)  # 1 ms in ns
    slaves = {s.name.decode(): s.index for s in ex.slave_infos()}
    assert set(slaves) == {"a", "b"}
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    assert ex.simulate_until(target_time=20_000_000)
    assert ex.status().current_time == 20_000_000

    def read(comp, name):
        refs = {v.name.decode(): v.reference for v in ex.slave_variables(slaves[comp])}
        return obs.last_real_values(slaves[comp], [refs[name]])[0]

    # every bound value took effect in libcosim (it reads the components' inline sets)
    for path, value in system.spec.parameters.items():
        comp, var = path.split(".", 1)
        assert read(comp, var) == value, path
    # after 20 steps: the same outputs as fmpy's SSP run, both Jacobi masters
    run = run_ssp(ssp)
    for path in ("a.tau[1]", "a.tau[3]", "b.tau[1]", "b.tau[2]"):
        comp, var = path.split(".", 1)
        assert np.isclose(read(comp, var), run.values[path][-1], rtol=1e-13, atol=0), path
