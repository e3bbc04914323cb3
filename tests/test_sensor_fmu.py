"""Sensor.fmu (fmus/sensor_fmu.py): validated by fmpy and our validator, FMI 2.0 and 3.0, and
stepped under fmpy against the measurement chain and delay line transcribed in Python."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave
from fmpy.validation import validate_fmu

from fmus.build import build_component_fmu
from fmus.sensor_fmu import seed_of, seed_parts
from fmus.validate import check_fmu
from plant.robot import TABLE2_ARM
from plant.urdf import write_urdf
from tests.test_sensor_noise import py_measure

N = 3
H = 1e-3


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    d = tmp_path_factory.mktemp("sensor")
    urdf = write_urdf(TABLE2_ARM)
    return (build_component_fmu("sensor", urdf, d / "2" / "Sensor.fmu"),
            build_component_fmu("sensor", urdf, d / "3" / "Sensor.fmu", fmi_version=3))


def test_both_versions_validate(fmus):
    for path in fmus:
        assert validate_fmu(str(path)) == []
        report = check_fmu(path)
        assert report.ok, report.text()


def test_seed_parts_round_trip():
    for seed in (0, 1, 2 ** 31 - 1, 2 ** 31, 2 ** 32 - 1, 2 ** 32, 2 ** 63 - 1, 0xDEADBEEF12345):
        hi, lo = seed_parts(seed)
        assert 0 <= hi < 2 ** 31 and -2 ** 31 <= lo < 2 ** 31
        assert seed_of(hi, lo) == seed
    for bad in (-1, 2 ** 63, 1.0, True):
        with pytest.raises(ValueError):
            seed_parts(bad)


def expected(inputs, seed, sq, sdq, counts, d):
    """(q_m, dq_m, tau_out) per step of issue 23's chain: the law's torque of step k - d,
    0.0 before the first d steps."""
    rows, prev, taus = [], np.zeros(N), []
    for k, (q, dq, tau) in enumerate(inputs):
        qm, dqm = py_measure(N, seed, k, sq, sdq, counts, q, dq, prev, H)
        taus.append(tau)
        out = taus[k - d] if k >= d else np.zeros(N)
        rows.append(np.concatenate([qm, dqm, out]))
        prev = qm
    return np.array(rows)


def run_fmu(path, inputs, params, fmi3=False):
    md = read_model_description(str(path))
    d = extract(str(path))
    try:
        vr = {v.name: v.valueReference for v in md.modelVariables}
        cls = FMU3Slave if fmi3 else FMU2Slave
        fmu = cls(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="s")
        fmu.instantiate()
        if fmi3:
            fmu.enterInitializationMode(startTime=0.0)
            for name, value in params.items():
                (fmu.setFloat64 if isinstance(value, float) else fmu.setInt32)([vr[name]],
                                                                               [value])
            ins, outs = [vr["q"], vr["dq"], vr["tau_in"]], [vr["q_m"], vr["dq_m"], vr["tau_out"]]

            def step_io(x):
                fmu.setFloat64(ins, list(np.concatenate(x)))
                return fmu.getFloat64(outs, nValues=3 * N)
        else:
            fmu.setupExperiment(startTime=0.0)
            for name, value in params.items():
                (fmu.setReal if isinstance(value, float) else fmu.setInteger)([vr[name]],
                                                                               [value])
            fmu.enterInitializationMode()
            ins = [vr[f"{b}[{i}]"] for b in ("q", "dq", "tau_in") for i in range(1, N + 1)]
            outs = [vr[f"{b}[{i}]"] for b in ("q_m", "dq_m", "tau_out") for i in range(1, N + 1)]

            def step_io(x):
                fmu.setReal(ins, list(np.concatenate(x)))
                return fmu.getReal(outs)
        step_io(inputs[0])
        fmu.exitInitializationMode()
        rows = []
        for k, x in enumerate(inputs):
            rows.append(step_io(x))
            fmu.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
        fmu.terminate()
        fmu.freeInstance()
        return np.array(rows)
    finally:
        shutil.rmtree(d, ignore_errors=True)


def random_inputs(k_steps, rng):
    return [(rng.uniform(-3, 3, N), rng.uniform(-5, 5, N), rng.uniform(-50, 50, N))
            for _ in range(k_steps)]


CASES = [  # seed, sigma_q, sigma_dq, counts, d
    (0, 0.0, 0.0, 0, 0),
    (2 ** 63 - 1, 1e-3, 1e-1, 0, 1),
    (12345, 1e-4, 1e-2, 2 ** 16, 2),
    (2 ** 40 + 7, 0.0, 0.0, 2 ** 12, 5),
    (99, 1e-5, 1e-3, 2 ** 20, 8),
]


@pytest.mark.parametrize("seed,sq,sdq,counts,d", CASES)
def test_fmu_steps_the_chain_bit_for_bit(fmus, seed, sq, sdq, counts, d):
    inputs = random_inputs(40, np.random.default_rng(seed % 1000))
    hi, lo = seed_parts(seed)
    params = {"noise_q": sq, "noise_dq": sdq, "noise_seed_hi": hi, "noise_seed_lo": lo,
              "encoder_counts": counts, "delay_steps": d}
    want = expected(inputs, seed, sq, sdq, counts, d)
    got2 = run_fmu(fmus[0], inputs, params)
    assert got2.tobytes() == want.tobytes(), np.argwhere(got2 != want)[:5]
    got3 = run_fmu(fmus[1], inputs, params, fmi3=True)
    assert got3.tobytes() == want.tobytes()
    if (sq, sdq, counts, d) == (0.0, 0.0, 0, 0):    # the defaults pass everything through
        assert want.tobytes() == np.array([np.concatenate(x) for x in inputs]).tobytes()


@pytest.mark.parametrize("name,value,text", [
    ("encoder_counts", 1, "encoder_counts must be 0"),
    ("encoder_counts", -4, "encoder_counts must be 0"),
    ("delay_steps", 9, "delay_steps must be an integer from 0 to 8"),
    ("noise_q", -1e-3, "noise_q must be >= 0"),
    ("noise_dq", float("inf"), "noise_dq must be finite"),
    ("noise_seed_hi", -1, "noise_seed_hi must be an integer from 0"),
])
def test_bad_parameters_are_refused_by_name(fmus, name, value, text):
    from fmpy.fmi2 import fmi2Error

    from fmus.session import FMUSession

    md = read_model_description(str(fmus[0]))
    d = extract(str(fmus[0]))
    try:
        s = FMUSession(d, instance_name="bad", model_description=md)
        try:
            s.fmu.setupExperiment(startTime=0.0)
            if isinstance(value, float):
                s.set_real({name: value})
            else:
                s.fmu.setInteger([next(v.valueReference for v in md.modelVariables
                                       if v.name == name)], [value])
            s.fmu.enterInitializationMode()
            assert s.status("fmi2ExitInitializationMode") == fmi2Error
            assert any(text in m for m in s.errors()), s.errors()
        finally:
            s.close()
    finally:
        shutil.rmtree(d, ignore_errors=True)
