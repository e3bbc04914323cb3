"""The disturbance's coefficients and the circle as `fxsmc run` options, scenario fields and
config keys: absent, or given with the paper's values, the run is today's run bit for bit."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cosim.parts import disturbance_for, reference_for
from cosim.scenario import CIRCLE_FIELDS, DISTURBANCE_VECTORS, Scenario
from plant.disturbance import PaperDisturbance
from plant.robot import TABLE2_ARM
from plant.trajectory import paper_reference

REPO = Path(__file__).resolve().parents[1]
PAPER_FLAGS = ["--disturbance-model", "paper", "--friction-coulomb", "0.1,0.1,0.1",
               "--friction-viscous", "2,2,2", "--tau-ext-modulated", "2.5,2.3,3.5",
               "--tau-ext-cubic=-2.2,-4.2,3.2", "--tau-ext-omega", "10",
               "--tau-ext-phase=-20", "--circle-center", "0.85,0.2,0.7",
               "--circle-radius", "0.2", "--circle-omega", "0.5", "--circle-drift=-0.01"]


def _fxsmc(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "fxsmc.cli", *args], capture_output=True,
                          text=True)


def _run(tmp_path, name, *extra):
    out = tmp_path / f"{name}.mcap"
    r = _fxsmc("run", "--law", "NFTSMC2", "--via", "python", "--plant", "reference",
               "--duration", "0.05", "--out", str(out), "--no-progress", *extra)
    return r, out


def test_the_defaults_are_the_papers_and_leave_the_scenario_as_it_was():
    s = Scenario()
    new = ("disturbance_model", *DISTURBANCE_VECTORS, "tau_ext_omega_rps", "tau_ext_phase_rad",
           *CIRCLE_FIELDS)
    assert not set(new) & set(s.to_dict())  # recordings' metadata unchanged
    assert disturbance_for(s, 3) == PaperDisturbance()  # Section 4's a, c as before
    t = np.linspace(0.0, 20.0, 401)
    got = reference_for(s, TABLE2_ARM).sample(t)
    want = paper_reference().sample(t)
    assert all((a == b).all() for a, b in zip(got, want, strict=True))
    explicit = Scenario(circle_center_m=(0.85, 0.2, 0.7), circle_radius_m=0.2,
                        circle_omega_rps=0.5, circle_drift_mps=-0.01)
    got = reference_for(explicit, TABLE2_ARM).sample(t)
    assert all((a == b).all() for a, b in zip(got, want, strict=True))
    assert Scenario.from_dict(explicit.to_dict()) == explicit


def test_the_papers_values_given_as_options_give_the_same_run_bit_for_bit(tmp_path):
    from cosim.recording import read_metadata, read_run

    r0, default = _run(tmp_path, "default")
    r1, explicit = _run(tmp_path, "explicit", *PAPER_FLAGS)
    assert r0.returncode == 0 and r1.returncode == 0, r1.stderr
    a, b = read_run(default), read_run(explicit)
    assert list(a) == list(b)
    for topic in a:
        assert a[topic].equals(b[topic]), topic
    scenario = read_metadata(explicit)["fxsmc.run"]["scenario"]
    assert scenario["circle_radius_m"] == 0.2 and scenario["tau_ext_cubic_nm"] == [-2.2, -4.2, 3.2]


def test_other_values_change_the_run(tmp_path):
    from cosim.recording import read_run

    _, default = _run(tmp_path, "default")
    r, wide = _run(tmp_path, "wide", "--circle-radius", "0.25", "--circle-center", "0.8,0.2,0.7")
    assert r.returncode == 0, r.stderr
    x_d = read_run(wide)["/ee"][["x_d[1]", "x_d[2]", "x_d[3]"]].to_numpy()
    assert np.allclose(x_d[0], (0.8, 0.2, 0.95), atol=1e-9)  # Z = z0 + r cos(0)
    r, calm = _run(tmp_path, "calm", "--disturbance-model", "none")
    assert r.returncode == 0, r.stderr
    delta = read_run(calm)["/uncertainty"]
    assert not delta.equals(read_run(default)["/uncertainty"])


@pytest.mark.parametrize("extra, fragment", [
    (["--circle-radius", "3"], "--circle-radius: at t = 0 s the point"),
    (["--circle-radius=-0.1"], "--circle-radius: must be > 0"),
    (["--friction-coulomb", "1,2"], "--friction-coulomb '1,2': expected 3 numbers, got 2"),
    (["--friction-viscous=-1,0,0"], "--friction-viscous: friction must be >= 0"),
    (["--circle-center", "1,2"], "--circle-center '1,2': expected 3 numbers"),
    (["--tau-ext-omega", "nan"], "--tau-ext-omega"),
    (["--disturbance-model", "wild"], "invalid choice: 'wild'"),
])
def test_bad_values_are_one_line_exit_2_nothing_written(tmp_path, extra, fragment):
    r, out = _run(tmp_path, "bad", *extra)
    assert r.returncode == 2, r.stderr
    assert fragment in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert list(tmp_path.iterdir()) == []


def test_a_circle_option_on_an_arm_without_the_circle_is_refused(tmp_path, arm6_urdf):
    r, _ = _run(tmp_path, "a", "--urdf", str(arm6_urdf), "--circle-radius", "0.1")
    assert r.returncode == 2 and "--circle-radius: a property of the circle" in r.stderr


def test_config_keys_are_validated_and_reach_every_run():
    from cosim.sweep import SweepError, check_config, load_config

    cfg = load_config(REPO / "workflows/config.yaml")
    cfg["studies"] = {"paper_case": cfg["studies"]["paper_case"]}
    cfg["defaults"].update(circle_radius_m=0.25, tau_ext_cubic_nm=[0.0, -4.2, 3.2])
    runs = check_config(cfg, REPO / "workflows/config.schema.yaml")
    assert {(r.scenario.circle_radius_m, r.scenario.tau_ext_cubic_nm) for r in runs.values()} \
        == {(0.25, (0.0, -4.2, 3.2))}
    for bad, fragment in (({"circle_radius_m": 0}, "defaults.circle_radius_m"),
                          ({"friction_coulomb_nm": [0.1]}, "friction_coulomb_nm: 1 values"),
                          ({"circle_radius_m": 2.0}, "circle_radius_m: at t = 0 s"),
                          ({"disturbance_model": "off"}, "defaults.disturbance_model")):
        c = {**cfg, "defaults": {**cfg["defaults"], **bad}}
        with pytest.raises(SweepError) as info:
            check_config(c, REPO / "workflows/config.schema.yaml")
        assert fragment in str(info.value), str(info.value)


def test_the_system_binds_a_changed_circle_and_disturbance():
    from cosim.system_build import _disturbance_and_circle

    assert _disturbance_and_circle(Scenario(), 3, {"circle_x0": None}) == {}
    got = _disturbance_and_circle(Scenario(circle_radius_m=0.25, tau_ext_phase_rad=0.5), 3,
                                  {"circle_x0": None})
    assert got["reference.circle_y_amp"] == got["reference.circle_z_amp"] == 0.25
    assert got["plant.phase_d"] == 0.5 and got["plant.cubic[1]"] == -2.2


def test_a_system_of_a_changed_circle_and_disturbance_follows_our_master(tmp_path):
    """The system FMU with the scenario's circle and coefficients bound: the same torques as
    our master on the same scenario (to 1e-9 N m over 0.5 s, as for the paper case), and
    not those of the paper's circle."""
    from cosim.loop import simulate
    from cosim.system_build import build_system, component_fmu
    from cosim.system_run import run_system_fmu

    parts = {"plant_fmu": component_fmu("plant", tmp_path / "parts"),
             "reference_fmu": component_fmu("reference", tmp_path / "parts")}
    common = dict(law="NFTSMC1", plant="reference", via="fmu", duration_s=0.5)
    sc = Scenario(**common, circle_radius_m=0.25, circle_center_m=(0.8, 0.2, 0.7),
                  tau_ext_phase_rad=0.5, tau_ext_cubic_nm=(0.0, -4.2, 3.2))
    _, fmu = build_system(sc, tmp_path / "system", **parts)
    run = run_system_fmu(fmu)
    tau = np.column_stack([run.values[f"law.tau[{i}]"] for i in (1, 2, 3)])[:-1]
    assert np.max(np.abs(tau - simulate(sc, progress=False).signals["tau"])) <= 1e-9
    paper = simulate(Scenario(**common), progress=False).signals["tau"]
    assert np.max(np.abs(tau - paper)) > 1e-3
