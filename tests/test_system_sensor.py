"""The FMI system with the implementation effects (issue 23): Sensor.fmu between plant and law.

- every effect off: the system files are the ones built before the effects existed (the
  same bytes as a build without the flags; the SSD and the parameter set as built by the
  code before issue 23);
- effects on: the system FMU and the ordered .ssp run are one schedule, bit for bit; the
  measurement the law receives is cosim.sensor's chain of the plant's true q, dq, bit for
  bit, and the plant's torque is the law's of d steps earlier, bit for bit; against our
  master (`fxsmc run` with the same flags) the Table 4 metrics agree within 2 %, as today's
  system test asks of the system without effects.
"""

from __future__ import annotations

import hashlib
import zipfile
from dataclasses import replace

import numpy as np
import pytest

from cosim.loop import simulate
from cosim.scenario import Scenario
from cosim.sensor import MeasurementChain, TorqueDelay
from cosim.system_build import build_system
from cosim.system_run import run_ssp_ordered, run_system_fmu
from fmus.sensor_fmu import seed_of
from tests.test_system_cli import _run
from tests.test_system_loop import (
    TOL,
    _metrics,
    parts,  # noqa: F401 - the fixture
    run_result,
    worst_difference,
)

# sha256 of SystemStructure.ssd and resources/FxNTSMC.ssv of `fxsmc system build --law
# FxNTSMC` (paper case), built by the code before issue 23 (commit d17cfd2): with the
# effects off the system must stay that file
PRE_EFFECTS_SHA256 = {
    "SystemStructure.ssd": "0c0ccb872d2c6b5d278ae0e5de2a0e317cf71c603d3fb8c060475ee95152c0ff",
    "resources/FxNTSMC.ssv": "f6a22c7b734410b46212c8fc92b23e090d2c50d6235e15a359910e43d9a8334e",
}
N = 3


def _members(path) -> dict[str, bytes]:
    with zipfile.ZipFile(path) as zf:
        return {name: zf.read(name) for name in zf.namelist()}


def test_with_every_effect_off_the_system_files_are_todays(tmp_path, parts):  # noqa: F811
    fmus = ["--plant-fmu", str(parts["plant_fmu"]), "--reference-fmu",
            str(parts["reference_fmu"])]
    rc, err = _run(["system", "build", "--law", "FxNTSMC", *fmus, "--out", str(tmp_path / "plain")])
    assert rc == 0, err
    rc, err = _run(["system", "build", "--law", "FxNTSMC", *fmus, "--delay-steps", "0",
                    "--noise-q", "0", "--noise-dq", "0.0", "--noise-seed", "0",
                    "--out", str(tmp_path / "off")])
    assert rc == 0, err
    for name in ("FxNTSMC.ssp", "FxNTSMC-system.fmu"):
        assert (tmp_path / "plain" / name).read_bytes() == (tmp_path / "off" / name).read_bytes()
    ssp = _members(tmp_path / "plain" / "FxNTSMC.ssp")
    for name, digest in PRE_EFFECTS_SHA256.items():
        assert hashlib.sha256(ssp[name]).hexdigest() == digest, name
    # a seed without a sigma is no effect: no sensor (the seed is in the scenario record)
    rc, err = _run(["system", "build", "--law", "FxNTSMC", *fmus, "--noise-seed", "12345",
                    "--out", str(tmp_path / "seed")])
    assert rc == 0, err
    for folder in ("plain", "seed"):
        for name in ("FxNTSMC.ssp", "FxNTSMC-system.fmu"):
            assert not any("ensor" in m for m in _members(tmp_path / folder / name))
    assert _members(tmp_path / "seed" / "FxNTSMC.ssp")["SystemStructure.ssd"] == \
        ssp["SystemStructure.ssd"]


@pytest.mark.parametrize("args,message", [
    (["--delay-steps", "-1"], "--delay-steps: must be an integer >= 0"),
    (["--noise-q=-1e-3"], "--noise-q: must be a finite number >= 0"),
    (["--noise-dq", "nan"], "--noise-dq 'nan': must be finite"),
    (["--encoder-counts", "1"], "--encoder-counts: must be an integer >= 2"),
    (["--noise-seed", str(2 ** 63)], "--noise-seed: must be an integer in [0, 2^63)"),
    (["--substep", "3e-4"], "--substep: 0.0003 does not divide step_s 0.001"),
    # the Scenario's rule (cosim.scenario.MAX_DELAY_STEPS: Sensor.fmu's capacity)
    (["--delay-steps", "1001"], "--delay-steps: 1001 is more than 1000 (the torques "
                                "Sensor.fmu holds"),
    # beyond an FMI Integer: refused before any FMU is built (was fmpy's traceback)
    (["--encoder-counts", str(2 ** 31)], "--encoder-counts 2147483648: the FMI system's "
                                         "Sensor.fmu takes at most 2147483647"),
])
def test_bad_effect_flags_are_one_line_exit_2_nothing_written(tmp_path, args, message):
    out = tmp_path / "sys"
    rc, err = _run(["system", "build", "--law", "FxNTSMC", "--duration", "0.01", *args,
                    "--out", str(out)])
    assert rc == 2 and message in err, err
    assert len(err.strip().splitlines()) == 1, err
    assert not out.exists()


def effects_scenario(encoder: bool, **kw) -> Scenario:
    fields = dict(delay_steps=2, noise_q=1e-4, noise_dq=1e-2, noise_seed=2 ** 63 - 1,
                  substep_s=1e-4)
    if encoder:
        fields["encoder_counts"] = 2 ** 16
    fields.update(kw)
    return Scenario(law="FxNTSMC", params="paper", plant="reference", via="fmu", **fields)


def series(run, base: str) -> np.ndarray:
    return np.column_stack([run.values[f"{base}[{i}]"] for i in range(1, N + 1)])


@pytest.fixture(scope="module", params=[True, False], ids=["encoder", "noise"])
def effect_runs(request, tmp_path_factory, parts):  # noqa: F811
    sc = effects_scenario(request.param, duration_s=2.0)
    tmp = tmp_path_factory.mktemp("effects")
    ssp, fmu = build_system(sc, tmp / "system", **parts)
    return sc, ssp, {"fmu": run_system_fmu(fmu), "ordered": run_ssp_ordered(ssp)}, tmp


def test_the_sensor_is_in_both_files_with_the_scenarios_parameters(effect_runs):
    sc, ssp, runs, _ = effect_runs
    p = runs["fmu"].parameters
    assert seed_of(p["sensor.noise_seed_hi"], p["sensor.noise_seed_lo"]) == sc.noise_seed
    assert (p["sensor.noise_q"], p["sensor.noise_dq"], p["sensor.delay_steps"]) == \
        (sc.noise_q, sc.noise_dq, sc.delay_steps)
    assert p["sensor.encoder_counts"] == (sc.encoder_counts or 0)
    assert p["plant.substeps"] == 10
    assert "resources/Sensor.fmu" in _members(ssp)


def test_system_fmu_is_the_ordered_ssp_run_bit_for_bit(effect_runs):
    _, _, runs, _ = effect_runs
    f, s = runs["fmu"], runs["ordered"]
    assert np.array_equal(f.t, s.t) and set(s.values) <= set(f.values)
    for name, x in s.values.items():
        assert x.tobytes() == f.values[name].tobytes(), name


def test_the_law_receives_cosim_sensors_measurement_and_the_plant_the_delayed_torque(
        effect_runs):
    """The chain of cosim.sensor on the plant's own true q, dq, step by step: the q_m, dq_m
    the law got, bit for bit; the plant's torque is the law's of d steps earlier (0.0
    before), bit for bit."""
    sc, _, runs, _ = effect_runs
    run = runs["fmu"]
    q, dq = series(run, "plant.q"), series(run, "plant.dq")
    chain = MeasurementChain(N, sc.step_s, noise_q=sc.noise_q, noise_dq=sc.noise_dq,
                             seed=sc.noise_seed, encoder_counts=sc.encoder_counts)
    want = [chain.measure(k, q[k], dq[k]) for k in range(q.shape[0])]
    assert np.array([w[0] for w in want]).tobytes() == series(run, "sensor.q_m").tobytes()
    assert np.array([w[1] for w in want]).tobytes() == series(run, "sensor.dq_m").tobytes()
    assert not np.array_equal(series(run, "sensor.q_m"), q)     # the effects are on
    delay = TorqueDelay(sc.delay_steps, N, 0)
    tau = series(run, "law.tau")
    applied = np.array([delay.push(t, np.zeros(0))[0] for t in tau])
    assert applied.tobytes() == series(run, "sensor.tau_out").tobytes()
    assert not applied[:sc.delay_steps].any() and applied[sc.delay_steps:].any()


def test_effects_system_metrics_within_2_percent_of_our_master(effect_runs):
    sc, _, runs, tmp = effect_runs
    master = _metrics(simulate(sc, progress=False), tmp / "master.mcap", (0.5, 2.0))
    assert master["status"] == "completed"
    for name, run in runs.items():
        got = _metrics(run_result(run, sc, N), tmp / f"{name}.mcap", (0.5, 2.0))
        worst, diff = worst_difference(master, got)
        assert diff <= TOL, f"{name}: {worst} differs by {diff:.2%}"
    # and without the effects the same case is another run: the comparison can fail
    plain = _metrics(simulate(replace(sc, delay_steps=0, noise_q=0.0, noise_dq=0.0,
                                      encoder_counts=None), progress=False),
                     tmp / "plain.mcap", (0.5, 2.0))
    assert worst_difference(master, plain)[1] > TOL


def test_the_system_follows_our_master_step_for_step_until_switching_amplifies(effect_runs):
    """0.5 s: what the law stepped on (q_m, dq_m), the torque the plant held and the law's
    diagnostics of it, as `fxsmc system run` records them, against our master's recording
    of the same scenario: within 1e-9 (the plant FMU and the reference plant agree to about
    1e-12; the noise is the same numbers in both)."""
    sc, _, runs, _ = effect_runs
    k = 500
    master = simulate(replace(sc, duration_s=k * sc.step_s), progress=False).signals
    for name, run in runs.items():
        got = run_result(run, sc, N).signals
        for sig in ("q_m", "dq_m", "tau", "s", "a_cmd", "v2_hat", "delta_hat", "q"):
            worst = np.max(np.abs(got[sig][:k] - master[sig][:k]))
            assert worst <= 1e-9, f"{name} {sig}: {worst:g}"


@pytest.mark.slow
def test_noise_and_delay_20s_table4_metrics_within_2_percent_of_our_master(tmp_path,
                                                                          parts):  # noqa: F811
    """The paper case over 20 s with d = 2 and noise on q and dq (measured: within 5e-5).
    Not with the encoder: there the two plants' ~1e-14 difference, amplified by the
    switching, first puts a count on the other side of a step after about 5.5 s, and the
    runs part (fmus/README.md); the 2 s cases above hold it."""
    from reports.metrics import TABLE4_WINDOW_S

    sc = effects_scenario(False, duration_s=20.0)
    _, fmu = build_system(sc, tmp_path / "system", **parts)
    master = _metrics(simulate(sc, progress=False), tmp_path / "master.mcap", TABLE4_WINDOW_S)
    got = _metrics(run_result(run_system_fmu(fmu), sc, N), tmp_path / "fmu.mcap",
                   TABLE4_WINDOW_S)
    worst, diff = worst_difference(master, got)
    assert diff <= TOL, f"{worst} differs by {diff:.2%}"


def test_under_a_jacobi_master_the_sensor_adds_a_step_each_way(tmp_path, parts):  # noqa: F811
    """fmpy's simulate_ssp makes every connection one step late: with d = 0 the sensor's
    tau_out is the law's tau of one row earlier (then one more step to the plant), so the
    plant holds the law's torque of two steps earlier, one more than without the sensor
    (fmus/README.md)."""
    from cosim.system_run import run_ssp

    sc = effects_scenario(False, delay_steps=0, duration_s=0.05)
    ssp, _ = build_system(sc, tmp_path / "system", **parts)
    run = run_ssp(ssp)
    law, out = series(run, "law.tau"), series(run, "sensor.tau_out")
    assert law[:-1].any() and out[1:].tobytes() == law[:-1].tobytes()
    assert not np.array_equal(out, law)
