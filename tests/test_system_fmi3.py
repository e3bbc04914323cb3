"""The paper's closed loop of FMI 3.0 components equals the FMI 2.0 system's, bit for bit.

`fxsmc system build --fmi-version 3` is refused (SSP 1.0 has no array connectors; fmpy's
simulate_ssp runs FMI 2.0 only: cosim/system_build.py, FMI3_SYSTEM_REASON). What the
FMI 3.0 FMUs would do in such a system is still checked here: Reference.fmu -> law FMU <->
Plant.fmu, all three built with --fmi-version 3 and driven with fmpy's FMU3Slave in the
FMI 2.0 .ssp's connection order with its parameter set (the schedule of
`fxsmc system run X.ssp --schedule ordered`), give the same series as that run of the FMI
2.0 system, to the bit: the two versions share one C core.
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest

from cosim.scenario import Scenario
from cosim.system_build import build_system, component_fmu
from cosim.system_run import run_ssp_ordered
from fmus.build import build_component_fmu, build_fmu
from fmus.system.ssp import read_ssp
from plant.robot import TABLE2_ARM
from plant.urdf import write_urdf


def _arrays(parameters: dict, comp: str) -> dict[str, list]:
    """{"law.Gamma[2]": v, "law.beta": b, ...} of one component -> {"Gamma": [..], "beta": [b]}."""
    out: dict[str, list] = {}
    for name, value in parameters.items():
        c, var = name.split(".", 1)
        if c == comp:
            base, _, index = var.partition("[")
            vals = out.setdefault(base, [])
            i = int(index[:-1]) - 1 if index else 0
            vals.extend([None] * (i + 1 - len(vals)))
            vals[i] = value
    return out


def run_fmi3_ordered(fmus: dict[str, Path], ssp: Path) -> dict[str, np.ndarray]:
    """The .ssp's system with the FMI 3.0 FMUs in place of its components: {"law.tau[1]":
    (K,), ...} at t0 .. T, for every connected output of the .ssp (the ordered run's rows)."""
    from fmpy import extract, read_model_description
    from fmpy.fmi3 import FMU3Slave

    with tempfile.TemporaryDirectory() as tmp:
        spec, _ = read_ssp(ssp, tmp)
    h, t0 = spec.step_s, spec.start_time_s
    n_steps = round((spec.stop_time_s - t0) / h)
    dirs, parts, md = [], {}, {}
    try:
        for comp, path in fmus.items():
            md[comp] = read_model_description(str(path))
            assert md[comp].fmiVersion == "3.0"
            dirs.append(extract(str(path)))
            parts[comp] = FMU3Slave(guid=md[comp].guid, unzipDirectory=dirs[-1],
                                    modelIdentifier=md[comp].coSimulation.modelIdentifier,
                                    instanceName=comp)
        var = {c: {v.name: v for v in m.modelVariables} for c, m in md.items()}
        for f in parts.values():
            f.instantiate()
        for comp, f in parts.items():
            for base, values in _arrays(spec.parameters, comp).items():
                v = var[comp][base]
                if v.type == "Float64":
                    f.setFloat64([v.valueReference], [float(x) for x in values])
                elif v.type == "Int32":
                    f.setInt32([v.valueReference], [int(x) for x in values])
                else:
                    raise AssertionError(f"{comp}.{base}: type {v.type}")
        # the connections grouped per array: (src comp, src vr, dst comp, dst vr)
        wired: list[tuple[str, int, str, int]] = []
        size: dict[tuple[str, int], int] = {}       # elements of each connected output
        for a, b in spec.connections:
            (ca, va), (cb, vb) = a.split(".", 1), b.split(".", 1)
            link = (ca, var[ca][va.split("[")[0]].valueReference,
                    cb, var[cb][vb.split("[")[0]].valueReference)
            if link not in wired:
                wired.append(link)
            size[link[:2]] = size.get(link[:2], 0) + 1

        def propagate():
            for ca, va, cb, vb in wired:
                parts[cb].setFloat64([vb], parts[ca].getFloat64([va], size[(ca, va)]))

        for f in parts.values():
            f.enterInitializationMode(startTime=t0, stopTime=spec.stop_time_s)
        propagate()
        for f in parts.values():
            f.exitInitializationMode()
        outputs = sorted({(ca, va) for ca, va, _, _ in wired})
        names = {(ca, va): next(v.name for v in var[ca].values() if v.valueReference == va
                                and v.causality == "output") for ca, va in outputs}
        rows = {k: [] for k in outputs}
        for k in range(n_steps + 1):
            for ca, va in outputs:
                rows[(ca, va)].append(parts[ca].getFloat64([va], size[(ca, va)]))
            if k == n_steps:
                break
            for f in parts.values():
                f.doStep(currentCommunicationPoint=t0 + k * h, communicationStepSize=h)
            propagate()
        for f in parts.values():
            f.terminate()
            f.freeInstance()
    finally:
        for d in dirs:
            shutil.rmtree(d, ignore_errors=True)
    out = {}
    for (ca, va), series in rows.items():
        a = np.array(series)
        for i in range(a.shape[1]):
            out[f"{ca}.{names[(ca, va)]}[{i + 1}]"] = a[:, i]
    return out


@pytest.mark.parametrize("law", ["FxNTSMC", "NFTSMC2"])
def test_fmi3_components_close_the_loop_bit_identically_to_the_fmi2_system(tmp_path, law):
    sc = Scenario(law=law, params="paper", plant="reference", via="fmu", duration_s=1.0)
    urdf = write_urdf(TABLE2_ARM)
    parts = {"plant_fmu": component_fmu("plant", tmp_path),
             "reference_fmu": component_fmu("reference", tmp_path)}
    ssp, _ = build_system(sc, tmp_path / "fmi2", check_steps=0, **parts)
    fmi2 = run_ssp_ordered(ssp)
    d3 = tmp_path / "fmi3"
    d3.mkdir()
    fmus3 = {"reference": build_component_fmu("reference", urdf, d3 / "Reference.fmu",
                                              fmi_version=3),
             "law": build_fmu(law, urdf, d3 / f"{law}.fmu", params="paper", fmi_version=3),
             "plant": build_component_fmu("plant", urdf, d3 / "Plant.fmu", fmi_version=3)}
    fmi3 = run_fmi3_ordered(fmus3, ssp)
    assert {"law.tau[1]", "plant.q[3]", "reference.q_d[2]"} <= set(fmi3)
    for name, series in fmi3.items():
        assert series.shape == fmi2.values[name].shape == (1001,), name
        assert np.array_equal(series, fmi2.values[name]), \
            (name, float(np.max(np.abs(series - fmi2.values[name]))))
    # the loop moved: not a comparison of two constant series
    assert np.ptp(fmi3["plant.q[1]"]) > 1e-3 and np.ptp(fmi3["law.tau[1]"]) > 1.0
