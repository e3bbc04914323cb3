"""The implementation effects in the closed loop (cosim/loop.py with cosim/sensor.py): off,
every run is the run of the code before them, bit for bit; on, the law steps on the
chain's measurement in both paths alike, and the plant holds the delayed torque."""

from __future__ import annotations

import hashlib
import json
import math

import numpy as np
import pytest

from cosim import sensor
from cosim.loop import simulate, write_run
from cosim.parts import PythonController, arm_for, law_params
from cosim.recording import read_metadata, read_run
from cosim.scenario import Scenario
from reports.metrics import metrics_from_mcap, metrics_from_result

# Default runs of the code at d17cfd2 (before the effects existed), digested as `_digest`
# does: the recording's frames (topics, columns, float64 bytes), its metrics over [0.1, T]
# and its metadata's scenario, each sha256. Derived by running that commit's tree (`git
# archive d17cfd2`, first on PYTHONPATH) with this file's _digest, on this project's pinned
# environment; the FMU cases through FMUs that commit built.
MAIN = {
    "fxntsmc-fmu-pybullet": (
        dict(law="FxNTSMC", duration_s=0.6),
        "0f39f12a341356ef94e519d477e11c555da205cc6dd30ee32ab8694b9fb5068f",
        "e2fcf53fbf3a623878947f53c427155f520b885c07b4f001230dfa0aa8a8c536",
        "01677e786dc2a21f7f08c26aca02808440b6b313d54088c503ac5a4d712341f5"),
    "nftsmc1-python-reference": (
        dict(law="NFTSMC1", via="python", plant="reference", duration_s=0.3),
        "77ce4f084e49238d2a6c94762e54d9bea1ddb4520e45eec9170e42a5a0f89b8e",
        "658c2e5b5c3038ed243ad030eb784e6a79665f64b3526e718532b7f4f3e6e9af",
        "9c88677d6fffda49b410f25466f46e01ba31721436c485bfa73df91ff3277452"),
    "ctc-fmu-reference-equal": (
        dict(law="CTC", params="equal-gain", plant="reference", duration_s=0.3),
        "27d29e699d43b519e012671df93aa362ab2216642f521a81fc578f5caa4b84cd",
        "6454b35d29e93756293c6f7bb68e844e2eff194d1db9d3ff48fe4323f1755ff1",
        "f1d8c3d75b16c76b0f51701fef013f2354ee69b8eee41ed39653a0fe6ed63555"),
    "nftsmc2-python-pybullet-substeps": (
        dict(law="NFTSMC2", via="python", substeps=7, step_s=0.002, duration_s=0.6),
        "835b1a359755f8beab36aabfba8ef972f2f1e1ff2ff3910360741e8b8295d809",
        "c09a0d4e618ca8b7a630f6e65d5296312d8e0ab7524881925596d97b98059f96",
        "b8b32acc6f6c32d998852c9eb41d2abbf6a0661573c262782bc796b58b054030"),
}


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _digest(sc: Scenario, path) -> tuple[str, str, str]:
    res = simulate(sc, progress=False)
    write_run(res, path)
    frames = read_run(path)
    h = hashlib.sha256()
    for topic in sorted(frames):
        df = frames[topic]
        h.update(topic.encode())
        for col in df.columns:
            h.update(col.encode())
            h.update(np.ascontiguousarray(df[col].to_numpy(dtype=np.float64)).tobytes())
    m = metrics_from_mcap(path, window_s=(0.1, sc.duration_s))
    assert metrics_from_result(res, window_s=(0.1, sc.duration_s)) == m
    scen = read_metadata(path)["fxsmc.run"]["scenario"]
    return (h.hexdigest(), _sha(json.dumps(m, sort_keys=True).encode()),
            _sha(json.dumps(scen, sort_keys=True).encode()))


@pytest.mark.parametrize("case", sorted(MAIN))
def test_default_runs_are_those_of_the_code_before_the_effects(case, tmp_path):
    kw, frames, metrics, scenario = MAIN[case]
    assert _digest(Scenario(**kw), tmp_path / "run.mcap") == (frames, metrics, scenario)


NOISY = dict(law="FxNTSMC", plant="reference", duration_s=0.2, noise_q=1e-4, noise_dq=1e-2,
             noise_seed=2 ** 63 - 1)


@pytest.fixture(scope="module")
def noisy_runs():
    return {via: simulate(Scenario(**NOISY, via=via), progress=False)
            for via in ("python", "fmu")}


def test_noise_is_the_same_in_process_and_through_the_fmu(noisy_runs):
    py, fmu = noisy_runs["python"].signals, noisy_runs["fmu"].signals
    for name in ("q_m", "dq_m", "q", "dq", "tau"):
        assert np.array_equal(py[name], fmu[name]), name


def test_the_measurement_is_the_true_state_plus_the_generators_noise(noisy_runs):
    """Recomputed from the recorded true state with cosim.sensor.normal, channel by channel."""
    s = noisy_runs["python"].signals
    seed = NOISY["noise_seed"]
    for k in range(s["q"].shape[0]):
        for j in range(3):
            assert s["q_m"][k, j] == s["q"][k, j] + 1e-4 * sensor.normal(seed, k, j)
            assert s["dq_m"][k, j] == s["dq"][k, j] + 1e-2 * sensor.normal(seed, k, 3 + j)
    noise = (s["q_m"] - s["q"]) / 1e-4
    assert abs(noise.mean()) < 5 / math.sqrt(noise.size)


def test_the_recording_holds_the_measurement_only_when_an_effect_is_on(noisy_runs,
                                                                        tmp_path):
    on = write_run(noisy_runs["fmu"], tmp_path / "on.mcap")
    frames = read_run(on)
    assert "/measured" in frames
    assert np.array_equal(frames["/measured"][["q_m[1]", "q_m[2]", "q_m[3]"]].to_numpy(),
                          noisy_runs["fmu"].signals["q_m"])
    assert frames["/measured"].attrs["units"] == {"dq_m": "rad/s", "q_m": "rad"}
    mem = noisy_runs["fmu"].frames()
    assert set(mem) == set(frames)
    for topic, df in frames.items():
        assert df.equals(mem[topic]), topic
    scen = read_metadata(on)["fxsmc.run"]["scenario"]
    assert (scen["noise_q"], scen["noise_dq"], scen["noise_seed"]) == (1e-4, 1e-2, 2 ** 63 - 1)
    assert "delay_steps" not in scen and "encoder_counts" not in scen
    off = simulate(Scenario(law="FxNTSMC", plant="reference", duration_s=0.05),
                   progress=False)
    assert "q_m" not in off.signals
    assert "/measured" not in read_run(write_run(off, tmp_path / "off.mcap"))


def test_encoder_run_steps_on_counts_and_their_backward_difference():
    sc = Scenario(law="NFTSMC2", via="python", plant="reference", duration_s=0.2,
                  encoder_counts=2 ** 12, noise_dq=5.0)   # the dq sensor is not used
    s = simulate(sc, progress=False).signals
    delta, h = 2 * math.pi / 2 ** 12, sc.step_s
    counts = np.round(s["q_m"] / delta)
    assert np.array_equal(counts * delta, s["q_m"])        # whole counts
    assert np.abs(s["q_m"] - s["q"]).max() <= delta / 2
    assert s["dq_m"][0].tolist() == [0.0, 0.0, 0.0]
    assert np.array_equal(s["dq_m"][1:], (s["q_m"][1:] - s["q_m"][:-1]) / h)
    assert len(np.unique(s["dq_m"][:, 2])) > 2             # it moves, in steps of delta/h
    assert np.allclose(s["dq_m"] * h / delta, np.round(s["dq_m"] * h / delta), atol=1e-6)


def test_the_plant_holds_the_torque_of_the_measurement_d_steps_before():
    """d = 3: the recorded torque (the one held) at t_k is what the law, stepped on the
    recorded measurements from t_0, gave at t_{k-3}; zeros before (and the diagnostics
    travel with it). Replayed with a fresh in-process controller, FxNTSMC (a state)."""
    d = 3
    sc = Scenario(law="FxNTSMC", via="fmu", plant="reference", duration_s=0.1,
                  delay_steps=d, noise_q=1e-5)
    res = simulate(sc, progress=False)
    s = res.signals
    arm = arm_for(sc)
    ctl = PythonController(sc.law, arm.urdf_text, law_params(sc, 3), sc.step_s,
                           gravity_mps2=arm.gravity_mps2)
    ctl.reset(s["q_m"][0], s["dq_m"][0])
    assert not s["tau"][:d].any() and not s["s"][:d].any() and not s["v2_hat"][:d].any()
    for k in range(s["q"].shape[0] - d):
        tau, diag = ctl.step(res.t[k], s["q_m"][k], s["dq_m"][k], s["q_d"][k], s["dq_d"][k],
                             s["ddq_d"][k])
        assert np.array_equal(tau, s["tau"][k + d]), k
        assert np.array_equal(diag[:3], s["s"][k + d]), k


def test_substep_holds_the_plants_step_while_h_varies(tmp_path):
    """h = 2 ms with substep_s = 0.1 ms is the run of 20 substeps, bit for bit; its
    recording says substep_s (and the substeps it gave)."""
    held = simulate(Scenario(law="NFTSMC1", via="python", duration_s=0.1, step_s=2e-3,
                             substep_s=1e-4), progress=False)
    plain = simulate(Scenario(law="NFTSMC1", via="python", duration_s=0.1, step_s=2e-3,
                              substeps=20), progress=False)
    for name, v in plain.signals.items():
        assert np.array_equal(held.signals[name], v), name
    assert "q_m" not in held.signals                    # no measurement effect: not recorded
    scen = read_metadata(write_run(held, tmp_path / "h.mcap"))["fxsmc.run"]["scenario"]
    assert scen["substep_s"] == 1e-4 and scen["substeps"] == 20


@pytest.mark.parametrize("effect", [{"delay_steps": 1}, {"noise_q": 1e-5}, {"noise_dq": 1e-3},
                                    {"encoder_counts": 2 ** 20}, {"noise_seed": 7}])
def test_each_effect_changes_the_run_and_its_default_does_not(effect):
    base = dict(law="FxNTSMC", via="python", plant="reference", duration_s=0.1)
    ref = simulate(Scenario(**base), progress=False).signals
    default = {k: Scenario.__dataclass_fields__[k].default for k in effect}
    same = simulate(Scenario(**base, **default), progress=False).signals
    assert set(same) == set(ref)
    for name in ref:
        assert np.array_equal(same[name], ref[name]), name
    if "noise_seed" in effect:       # a seed without noise draws nothing: the same run
        assert Scenario(**base, **effect).effects_on is False
        seeded = simulate(Scenario(**base, **effect, noise_q=1e-5), progress=False).signals
        other = simulate(Scenario(**base, noise_q=1e-5), progress=False).signals
        assert not np.array_equal(seeded["q_m"], other["q_m"])
        return
    on = simulate(Scenario(**base, **effect), progress=False).signals
    assert not np.array_equal(on["tau"], ref["tau"])
    assert not np.array_equal(on["q"][-1], ref["q"][-1])
