"""The paper's scenario in closed loop: every law x parameter set x plant, recorded and measured.

The twelve 20-second runs are simulated once per session, two at a time, and written to
MCAP; the metrics are computed from the files. The tests assert properties (finite,
bounded torque, the baselines track, the two plants agree), never the paper's numbers.
"""

from __future__ import annotations

import json
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from cosim.loop import simulate, write_run
from cosim.recording import read_metadata, read_run
from cosim.scenario import Scenario, ScenarioError
from reports.metrics import metrics_from_mcap

LAWS = ("FxNTSMC", "NFTSMC1", "NFTSMC2")
PSETS = ("paper", "equal-gain")
PLANTS = ("pybullet", "reference")
HOST = {"hostname": "test", "wall_clock_utc": "fixed"}


def _run_one(args) -> str:
    law, pset, plant, out = args
    result = simulate(Scenario(law=law, params=pset, plant=plant), progress=False)
    write_run(result, out, host=HOST)
    return out


@pytest.fixture(scope="session")
def paper_runs(tmp_path_factory) -> dict[tuple[str, str, str], dict]:
    root = tmp_path_factory.mktemp("paper_runs")
    jobs = [(law, pset, plant, str(root / f"{law}_{pset}_{plant}.mcap"))
            for law in LAWS for pset in PSETS for plant in PLANTS]
    with ProcessPoolExecutor(max_workers=2) as pool:
        paths = list(pool.map(_run_one, jobs))
    out = {}
    for (law, pset, plant, _), path in zip(jobs, paths, strict=True):
        out[(law, pset, plant)] = {"path": path, "metrics": metrics_from_mcap(path)}
    summary = {f"{k[0]}/{k[1]}/{k[2]}": {m: v["metrics"][m] for m in
               ("rmse_ex", "rmse_ey", "rmse_ez", "rmse_e1", "rmse_e2", "rmse_e3")}
               for k, v in out.items()}
    print(json.dumps(summary, indent=1))
    return out


@pytest.mark.parametrize("law", LAWS)
@pytest.mark.parametrize("pset", PSETS)
@pytest.mark.parametrize("plant", PLANTS)
def test_paper_scenario_runs_finite_and_bounded(paper_runs, law, pset, plant):
    run = paper_runs[(law, pset, plant)]
    m = run["metrics"]
    assert m["status"] == "completed", m["reason"]
    frames = read_run(run["path"])
    for df in frames.values():
        assert np.all(np.isfinite(df.to_numpy()))
    assert frames["/joint_state"]["t"].iloc[-1] == pytest.approx(19.999)
    assert len(frames["/joint_state"]) == 20000
    # a real actuator bound is not in the paper; this only catches a blown-up law
    assert max(m["peak_tau"]) < 5000.0
    if law == "FxNTSMC" and pset == "paper":
        # rad/s^2. (With equal-gain the true delta itself chatters, through the 0.2 M ddq
        # part of the lumped uncertainty, at the 13.1 rad/s^2 switching amplitude, and a
        # smooth estimate cannot follow it: there the RMSE is ~2.7 and only finite.)
        assert all(v < 0.5 for v in m["observer_rmse"])


@pytest.mark.parametrize("plant", PLANTS)
@pytest.mark.parametrize("law", ("NFTSMC1", "NFTSMC2"))
def test_baselines_track_the_circle(paper_runs, law, plant):
    m = paper_runs[(law, "paper", plant)]["metrics"]
    assert max(m["rmse_e1"], m["rmse_e2"], m["rmse_e3"]) < 0.05  # rad
    assert max(m["rmse_ex"], m["rmse_ey"], m["rmse_ez"]) < 0.05  # m


def test_equal_gain_fxntsmc_tracks(paper_runs):
    for plant in PLANTS:
        m = paper_runs[("FxNTSMC", "equal-gain", plant)]["metrics"]
        assert max(m["rmse_e1"], m["rmse_e2"], m["rmse_e3"]) < 1e-3


TOL_REL, TOL_ABS = 0.10, 1e-6


@pytest.mark.parametrize("law", LAWS)
@pytest.mark.parametrize("pset", PSETS)
def test_the_two_plants_agree_on_table4(paper_runs, law, pset):
    """PyBullet (semi-implicit Euler, 0.1 ms) vs the RK4 reference, closed loop.

    Tolerance: 10 % of the larger value plus 1e-6 (rad or m). Measured: within 1 % for
    every metric above 1e-4; the largest gap, ~5 %, is on the equal-gain FxNTSMC's
    residual of ~1e-5, which is set by chattering: the sign() terms switch at slightly
    different instants in the two integrators. The companion test below shows that a
    plant fault (the disturbance left out) moves these metrics far beyond this tolerance.
    """
    a = paper_runs[(law, pset, "pybullet")]["metrics"]
    b = paper_runs[(law, pset, "reference")]["metrics"]
    for key in ("rmse_ex", "rmse_ey", "rmse_ez", "rmse_e1", "rmse_e2", "rmse_e3"):
        tol = TOL_REL * max(a[key], b[key]) + TOL_ABS
        assert abs(a[key] - b[key]) <= tol, (key, a[key], b[key])


def test_the_agreement_tolerance_catches_a_plant_fault(paper_runs):
    """The same comparison against a plant without the paper's disturbance must fail."""
    good = paper_runs[("NFTSMC2", "paper", "pybullet")]["metrics"]
    faulty = simulate(Scenario(law="NFTSMC2", disturbance_scale=0.0), progress=False)
    assert faulty.completed
    s = faulty.signals
    e = s["q"] - s["q_d"]
    window = faulty.t >= 2.0
    rmse = np.sqrt(np.mean(e[window] ** 2, axis=0))
    failures = [k for k, v in zip(("rmse_e1", "rmse_e2", "rmse_e3"), rmse, strict=True)
                if abs(good[k] - v) > TOL_REL * max(good[k], v) + TOL_ABS]
    assert failures, (good, rmse)


def test_mcap_round_trip_equals_the_loop(tmp_path):
    scenario = Scenario(law="FxNTSMC", duration_s=0.3)
    result = simulate(scenario, progress=False)
    path = write_run(result, tmp_path / "run.mcap", host=HOST)
    frames = read_run(path)
    checks = {"/joint_state": ("q", "dq"), "/reference": ("q_d", "dq_d", "ddq_d"),
              "/control": ("tau", "s", "a_cmd"), "/observer": ("v2_hat", "delta_hat"),
              "/uncertainty": ("delta", "ddq"), "/ee": ("x", "x_d")}
    for topic, names in checks.items():
        df = frames[topic]
        assert np.array_equal(df["t"].to_numpy(), result.t)
        for name in names:
            width = result.signals[name].shape[1]
            cols = [f"{name}[{i + 1}]" for i in range(width)]
            assert np.array_equal(df[cols].to_numpy(), result.signals[name]), (topic, name)
    meta = read_metadata(path)["fxsmc.run"]
    assert meta["scenario"] == scenario.to_dict()
    assert meta["status"]["status"] == "completed"
    assert "pybullet" in meta["versions"] and meta["git_commit"]


def test_true_uncertainty_is_consistent_with_the_plant(tmp_path):
    """delta = ddq - (Z u + A): rebuilt from the nominal model, it matches the recording."""
    from controllers.nominal import NominalModel
    from plant.robot import TABLE2_ARM
    from plant.urdf import write_urdf

    result = simulate(Scenario(law="NFTSMC1", duration_s=0.05), progress=False)
    nom = NominalModel.from_urdf(write_urdf(TABLE2_ARM))
    s = result.signals
    for k in range(0, 50, 7):
        q, dq, tau = s["q"][k], s["dq"][k], s["tau"][k]
        m = 0.8 * np.array(nom.mass(q))
        rhs = tau - 0.8 * (np.array(nom.coriolis(q, dq)).ravel() + np.array(nom.gravity(q)).ravel())
        zu_plus_a = np.linalg.solve(m, rhs)
        assert np.allclose(s["delta"][k], s["ddq"][k] - zu_plus_a, rtol=1e-9, atol=1e-9)


def test_the_law_runs_on_a_six_dof_arm():
    # The paper's friction/disturbance coefficients are sized for the 15-34 kg links of
    # Table 2; on the generated arm's 2-4 kg links they exceed what (qbar + B) = 13.1 rad/s^2
    # can dominate, so this check runs with the model uncertainty (s = 0.2) only.
    scenario = Scenario(law="NFTSMC1", robot="arm6", reference="joint-sine", ic="on-path",
                        duration_s=3.0, disturbance_scale=0.0)
    result = simulate(scenario, progress=False)
    assert result.completed, result.reason
    assert result.signals["q"].shape == (3000, 6)
    err = result.signals["q"] - result.signals["q_d"]
    assert np.all(np.isfinite(result.signals["tau"]))
    assert np.max(np.abs(err[-500:])) < 1e-2
    fx = simulate(Scenario(law="FxNTSMC", params="equal-gain", robot="arm6",
                           reference="joint-sine", ic="on-path", duration_s=1.0,
                           disturbance_scale=0.0),
                  progress=False)
    assert fx.completed and fx.signals["v2_hat"].shape == (1000, 6)


# --- the scenario type ---------------------------------------------------------------------

def test_scenario_defaults_are_the_papers():
    s = Scenario()
    assert (s.law, s.params, s.ic, s.uncertainty_scale, s.duration_s, s.step_s, s.substeps) == (
        "FxNTSMC", "paper", "paper", 0.2, 20.0, 1e-3, 10)
    assert s.initial_position(None) == (-1.6, -1.0, -0.5)
    assert Scenario.from_dict(s.to_dict()) == s


@pytest.mark.parametrize("data, fragment", [
    ({"lawz": "FxNTSMC"}, "scenario.lawz: unknown key"),
    ({"law": "PID"}, "scenario.law: 'PID' is not one of"),
    ({"step_s": -1e-3}, "scenario.step_s: must be a finite number > 0"),
    ({"substeps": 0}, "scenario.substeps: must be an integer >= 1"),
    ({"substeps": 2.5}, "scenario.substeps"),
    ({"uncertainty_scale": 1.0}, "scenario.uncertainty_scale: 1.0 must satisfy"),
    ({"uncertainty_scale": "0.2"}, "scenario.uncertainty_scale: must be a finite number"),
    ({"ic": "custom"}, "scenario.q0_rad: required"),
    ({"q0_rad": [0, 0, 0]}, "scenario.q0_rad: given but ic is 'paper'"),
    ({"robot": "arm6"}, "scenario.reference: 'circle' needs robot arm3"),
    ({"param_overrides": {"beta": "x"}}, "scenario.param_overrides.beta"),
])
def test_scenario_rejects_bad_input_with_the_key_path(data, fragment):
    with pytest.raises(ScenarioError, match=fragment.replace("(", r"\(")):
        Scenario.from_dict(data)


def test_scenario_reports_every_problem_at_once():
    with pytest.raises(ScenarioError) as info:
        Scenario.from_dict({"step_s": 0, "substeps": 0, "law": "x"})
    assert len(info.value.problems) == 3


def test_run_files_are_deterministic(tmp_path):
    paths = []
    for i in range(2):
        r = simulate(Scenario(law="FxNTSMC", duration_s=0.2), progress=False)
        paths.append(write_run(r, tmp_path / f"r{i}.mcap", host=HOST))
    a, b = (Path(p).read_bytes() for p in paths)
    assert a == b
