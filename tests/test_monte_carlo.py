"""The Monte Carlo study (issue 14): sampled robots are physical and pure in (seed, i), the
plant really runs the sampled robot while the controller keeps the nominal model, bad
studies are refused before any job, and the workflow's sample files do not depend on the
number of cores; adding samples schedules only the new ones."""

from __future__ import annotations

import json
import math
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml

from cosim.monte_carlo import (
    MONTE_CARLO_STUDY,
    sample_scenario,
    study_from_config,
    study_problems,
)
from cosim.parts import arm_for, disturbance_for, plant_urdf_for
from cosim.scenario import Scenario
from cosim.sweep import SweepError, check_config
from plant.disturbance import PaperDisturbance, with_factors
from plant.perturbation import (
    DISTRIBUTIONS,
    draw_names,
    parse_distributions,
    sample_robot,
)
from plant.robot import TABLE2_ARM
from plant.urdf import write_urdf
from tests.workflow_plan import snakemake

REPO = Path(__file__).resolve().parents[1]
SCHEMA = REPO / "workflows/config.schema.yaml"
WIDE = {"mass_rel": [-0.9, 3.0], "com_rel": [-2.0, 2.0], "inertia_rel": [-0.99, 5.0],
        "payload_kg": [0.0, 10.0], "friction_rel": [-1.0, 1.0], "tau_ext_amp_rel": [-1.0, 1.0],
        "tau_ext_phase_rad": [-math.pi, math.pi], "ic_offset_rad": [-0.5, 0.5]}
DEFAULT_DISTS = yaml.safe_load((REPO / "workflows/config.yaml").read_text())[
    "studies"]["monte_carlo"]["distributions"]


def _config(**study) -> dict:
    mc = {"laws": ["FxNTSMC"], "params": ["paper"], "samples": 3, "seed": 0,
          "uncertainty_scale": 0.2, "distributions": dict(DEFAULT_DISTS), **study}
    return {"results": "results", "defaults": {"duration_s": 2.5, "via": "python"},
            "gains": {}, "initial_conditions": {}, "studies": {MONTE_CARLO_STUDY: mc}}


# ---------------------------------------------------------------------------- sampled robots
def test_sampled_robots_are_physically_valid():
    """Many draws from wide ranges: positive masses, positive definite inertias that obey the
    triangle inequality, a payload >= 0, friction and torque factors >= 0 (checked here on the
    numbers, not through the Link's own validation)."""
    dists = parse_distributions(WIDE)
    for i in range(600):
        s = sample_robot(TABLE2_ARM, dists, 7, i)
        for link in s.robot.links:
            assert link.mass_kg > 0
            inertia = np.diag(link.inertia_kgm2)
            assert np.linalg.eigvalsh(inertia).min() > 0
            a, b, c = link.inertia_kgm2
            assert a + b >= c and b + c >= a and a + c >= b, (i, link)
        assert s.payload_kg >= 0
        assert min(s.friction_factors) >= 0 and min(s.tau_ext_factors) >= 0
        assert set(s.drawn) == set(draw_names(3))
        rel = [abs(v) for k, v in s.drawn.items() if "_rel_" in k]
        assert s.perturbation_size == max(rel)
    # the inertias really vary per axis, and beyond what scaling principal moments keeps valid
    ratios = [np.array(sample_robot(TABLE2_ARM, dists, 7, i).robot.links[1].inertia_kgm2)
              / np.array(TABLE2_ARM.links[1].inertia_kgm2) for i in range(50)]
    assert np.ptp([r[0] / r[1] for r in ratios]) > 0.5


def test_a_sample_is_a_pure_function_of_seed_and_index():
    dists = parse_distributions(DEFAULT_DISTS)
    a, b = sample_robot(TABLE2_ARM, dists, 3, 5), sample_robot(TABLE2_ARM, dists, 3, 5)
    assert a == b and write_urdf(a.robot, tool_payload_kg=a.payload_kg) == write_urdf(
        b.robot, tool_payload_kg=b.payload_kg)
    for other in (sample_robot(TABLE2_ARM, dists, 3, 6), sample_robot(TABLE2_ARM, dists, 4, 5)):
        assert all(other.drawn[k] != a.drawn[k] for k in a.drawn)
    # sample i draws the same uniforms whatever the ranges: a range only maps them
    wide = sample_robot(TABLE2_ARM, parse_distributions(WIDE), 3, 5)
    for name in a.drawn:
        base = next(b for b in DISTRIBUTIONS if name.startswith(b))
        (lo0, hi0), (lo, hi) = DEFAULT_DISTS[base], WIDE[base]
        assert (a.drawn[name] - lo0) / (hi0 - lo0) == pytest.approx(
            (wide.drawn[name] - lo) / (hi - lo), abs=1e-12), name


def test_zero_ranges_give_the_nominal_robot_exactly():
    s = sample_robot(TABLE2_ARM, parse_distributions({}), 0, 11)
    assert write_urdf(s.robot, tool_payload_kg=s.payload_kg) == write_urdf(TABLE2_ARM)
    scenario, _ = sample_scenario(study_from_config(_config(distributions={})).job_spec(
        "FxNTSMC", "paper", 11))
    nominal = Scenario(duration_s=2.5, via="python")
    assert disturbance_for(scenario, 3) == disturbance_for(nominal, 3) == PaperDisturbance()
    assert plant_urdf_for(scenario, arm_for(scenario)) == arm_for(nominal).urdf_text


def test_disturbance_factors_default_to_the_paper_and_scale_each_coefficient():
    d = PaperDisturbance()
    assert with_factors(d) == d
    f = with_factors(d, friction=(0.5, 1.0, 2.0), tau_ext=(0.0, 1.0, 3.0), phase_offset_rad=0.5)
    assert f.coulomb_nm == (0.05, 0.1, 0.2) and f.viscous_nms == (1.0, 2.0, 4.0)
    assert f.modulated_nms == (0.0, 2.3, 10.5) and f.cubic_nm == (-0.0, -4.2, 3.2 * 3.0)
    assert f.phase_rad == -19.5
    with pytest.raises(ValueError, match="one per joint"):
        with_factors(d, friction=(1.0, 1.0))
    with pytest.raises(ValueError, match=">= 0"):
        with_factors(d, tau_ext=(1.0, -1.0, 1.0))


def test_scenario_fields_round_trip_and_old_scenarios_read_as_before():
    old = Scenario(duration_s=2.5)
    assert not {"plant_urdf_text", "friction_factors", "tau_ext_factors",
                "tau_ext_phase_offset_rad"} & set(old.to_dict())
    scenario, _ = sample_scenario(study_from_config(_config()).job_spec("FxNTSMC", "paper", 2))
    d = json.loads(json.dumps(scenario.to_dict()))
    assert Scenario.from_dict(d) == scenario
    with pytest.raises(ValueError, match="friction_factors"):
        Scenario(friction_factors=(1.0, -0.1, 1.0))


# ---------------------------------------------------------------- the plant runs the sample
def _sample_model(sample) -> pin.Model:
    """Pinocchio on the sample's URDF text."""
    text = write_urdf(sample.robot, tool_payload_kg=sample.payload_kg)
    model = pin.buildModelFromXML(text)
    model.gravity.linear = np.array([0.0, 0.0, -TABLE2_ARM.gravity_mps2])
    return model


def test_the_urdf_holds_the_drawn_values():
    """The sample's URDF read by pinocchio has the drawn masses, CoMs, inertias and payload,
    computed here from the nominal values and the draws."""
    spec = study_from_config(_config()).job_spec("FxNTSMC", "paper", 4)
    _, s = sample_scenario(spec)
    model = _sample_model(s)
    d = s.drawn
    for k, nominal in enumerate(TABLE2_ARM.links, start=1):
        ixx, iyy, izz = nominal.inertia_kgm2
        sig = np.array([iyy + izz - ixx, ixx + izz - iyy, ixx + iyy - izz]) / 2
        sig = sig * (1 + np.array([d[f"inertia_rel_{k}_{a}"] for a in "xyz"]))
        want_i = np.array([sig[1] + sig[2], sig[0] + sig[2], sig[0] + sig[1]])
        m = nominal.mass_kg * (1 + d[f"mass_rel_{k}"])
        c = np.array(nominal.com_m) * (1 + d[f"com_rel_{k}"])
        body = model.inertias[k]
        if k == 3:  # the payload is merged into the last link (a fixed joint) by pinocchio
            mp = d["payload_kg"]
            assert body.mass == pytest.approx(m + mp, rel=1e-12)
            tool = np.array(TABLE2_ARM.tool_offset_m)
            assert body.lever == pytest.approx((m * c + mp * tool) / (m + mp), abs=1e-12)
            continue
        assert body.mass == pytest.approx(m, rel=1e-12)
        assert body.lever == pytest.approx(c, abs=1e-12)
        assert np.diag(body.inertia) == pytest.approx(want_i, rel=1e-12)


def test_the_plant_simulates_the_sampled_robot():
    """One sample's closed loop replayed: a PyBullet plant on the sample's URDF with the
    sample's disturbance, driven by the loop's torques, gives the loop's states bit for bit;
    the nominal robot does not. And the plant's dynamics there are pinocchio's on that URDF,
    not the nominal's (which the controller keeps)."""
    from cosim.loop import simulate
    from plant.pybullet_plant import PyBulletPlant

    spec = study_from_config(_config(duration_s=0.05)).job_spec("FxNTSMC", "paper", 1)
    scenario, sample = sample_scenario(spec)
    result = simulate(scenario, progress=False)
    q, dq, tau = result.signals["q"], result.signals["dq"], result.signals["tau"]
    dist = with_factors(PaperDisturbance(), friction=sample.friction_factors,
                        tau_ext=sample.tau_ext_factors,
                        phase_offset_rad=sample.tau_ext_phase_offset_rad)
    sample_text = write_urdf(sample.robot, tool_payload_kg=sample.payload_kg)
    with tempfile.TemporaryDirectory() as tmp:
        paths = {}
        for name, text in (("sample", sample_text), ("nominal", write_urdf(TABLE2_ARM))):
            paths[name] = Path(tmp) / f"{name}.urdf"
            paths[name].write_text(text)
        end = {}
        for name, path in paths.items():
            with PyBulletPlant(path, disturbance=dist) as plant:
                plant.reset(q[0], dq[0])
                for k in range(len(tau) - 1):
                    plant.step(tau[k], scenario.step_s, scenario.substeps)
                end[name] = plant.q
                if name == "sample":
                    qs = [q[5], q[-1]]
                    model, data = _sample_model(sample), None
                    data = model.createData()
                    for qk in qs:
                        m_plant = plant.mass_matrix(qk)
                        m_pin = pin.crba(model, data, qk)
                        m_pin = np.triu(m_pin) + np.triu(m_pin, 1).T
                        assert m_plant == pytest.approx(m_pin, rel=1e-9, abs=1e-9)
                        acc = np.array([0.3, -0.2, 0.5])
                        assert plant.inverse_dynamics(qk, dq[5], acc) == pytest.approx(
                            pin.rnea(model, data, qk, dq[5], acc), rel=1e-9, abs=1e-9)
                    nominal = pin.buildModelFromXML(write_urdf(TABLE2_ARM))
                    m_nom = pin.crba(nominal, nominal.createData(), q[5])
                    m_nom = np.triu(m_nom) + np.triu(m_nom, 1).T
                    assert np.abs(plant.mass_matrix(q[5]) - m_nom).max() > 1e-2
    assert np.array_equal(end["sample"], q[-1])
    assert not np.allclose(end["nominal"], q[-1], rtol=0, atol=1e-9)


# ---------------------------------------------------------------------------- bad studies
@pytest.mark.parametrize("change, key", [
    ({"samples": 0}, "samples"),
    ({"samples": -3}, "samples"),
    ({"distributions": {"mass_rel": [0.2, -0.2]}}, "distributions.mass_rel"),
    ({"distributions": {"mass_rel": [-1.5, 0.2]}}, "distributions.mass_rel"),
    ({"distributions": {"payload_kg": [-1.0, 1.0]}}, "distributions.payload_kg"),
    ({"distributions": {"inertia_rel": [-1.2, 0.2]}}, "distributions.inertia_rel"),
    ({"distributions": {"friction_rel": [-2.0, 0.0]}}, "distributions.friction_rel"),
    ({"distributions": {"mass_rell": [-0.1, 0.1]}}, "mass_rell"),
])
def test_a_bad_study_is_one_error_naming_the_key(change, key):
    with pytest.raises(SweepError) as err:
        check_config(_config(**change), SCHEMA)
    assert len(err.value.problems) == 1, err.value.problems
    assert key in err.value.problems[0] and "monte_carlo" in err.value.problems[0]


def test_the_triangle_inequality_and_negative_mass_are_named():
    for dist, words in ((("inertia_rel", [-1.0, 0.0]), "triangle inequality"),
                        (("mass_rel", [-1.0, 0.0]), "mass"),
                        (("payload_kg", [-0.5, 0.0]), "negative")):
        with pytest.raises(SweepError, match=words):
            check_config(_config(distributions=dict([dist])), SCHEMA)


def test_the_default_config_has_the_study_and_it_expands():
    config = yaml.safe_load((REPO / "workflows/config.yaml").read_text())
    check_config(config, SCHEMA)
    study = study_from_config(config)
    assert study is not None and len(study.samples_list()) == (
        study.samples * len(study.laws) * len(study.params))
    assert study_from_config({"studies": {"paper_case": {}}}) is None


# ---------------------------------------------------------------------------- the workflow
def _smk(workdir: Path, configfile: Path, *args: str) -> subprocess.CompletedProcess:
    """Snakemake on the checkout's Snakefile (tests/workflow_plan.py: forked, a dry run once
    per session)."""
    return snakemake(["--snakefile", str(REPO / "Snakefile"), "--directory", str(workdir),
                      "--configfile", str(configfile), *args], cwd=workdir, timeout=900)


def _write_config(path: Path, samples: int) -> Path:
    cfg = _config(samples=samples, laws=["FxNTSMC", "NFTSMC2"], seed=5)
    cfg["defaults"] = {"duration_s": 2.1, "via": "python"}
    path.write_text(yaml.safe_dump(cfg))
    return path


def _jobs(out: str, rule: str) -> int:
    for line in out.splitlines():
        if line.split()[:1] == [rule]:
            return int(line.split()[1])
    return 0


@pytest.mark.slow
def test_samples_do_not_depend_on_cores_and_more_samples_run_only_the_new(tmp_path):
    runs = {}
    for cores in (1, 2):
        work = tmp_path / f"c{cores}"
        work.mkdir()
        cfg = _write_config(work / "mc.yaml", 3)
        r = _smk(work, cfg, "--cores", str(cores), "monte_carlo")
        assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
        files = sorted((work / "results/monte_carlo").rglob("*.json"))
        assert len(files) == 6 and all(f.stat().st_size < 300_000 for f in files)
        runs[cores] = {f.relative_to(work): f.read_bytes() for f in files}
    assert runs[1] == runs[2]
    doc = json.loads(next(iter(runs[1].values())))
    assert {"law", "params", "sample", "seed", "uncertainty_scale", "drawn",
            "perturbation_size", "metrics"} <= set(doc)
    assert doc["metrics"]["status"] == "completed" and "rmse_e1" in doc["metrics"]
    work = tmp_path / "c1"
    r = _smk(work, work / "mc.yaml", "--cores", "1", "-n", "monte_carlo")
    assert _jobs(r.stdout, "monte_carlo_sample") == 0, r.stdout  # finished: nothing to do
    # 13 samples: block 0 (samples 0-9, one job of ten) is now full, 10-12 are one job each:
    # the three old samples of the block it fills are redone, into the same bytes
    _write_config(work / "mc.yaml", 13)
    r = _smk(work, work / "mc.yaml", "--cores", "1", "-n", "monte_carlo")
    assert r.returncode == 0, r.stderr[-3000:]
    assert _jobs(r.stdout, "monte_carlo_batch") == 1 * 2, r.stdout
    assert _jobs(r.stdout, "monte_carlo_sample") == 3 * 2, r.stdout
    assert _jobs(r.stdout, "total") == 1 * 2 + 3 * 2 + 1, r.stdout  # + the target rule
    r = _smk(work, work / "mc.yaml", "--cores", "2", "monte_carlo")
    assert r.returncode == 0, r.stderr[-3000:]
    assert {rel: (work / rel).read_bytes() for rel in runs[1]} == runs[1]
    assert len(list((work / "results/monte_carlo").rglob("*.json"))) == 13 * 2
    # 20: block 1 fills; block 0 stays as it is
    _write_config(work / "mc.yaml", 20)
    r = _smk(work, work / "mc.yaml", "--cores", "1", "-n", "monte_carlo")
    assert _jobs(r.stdout, "monte_carlo_batch") == 1 * 2, r.stdout  # block 1 of each law
    assert _jobs(r.stdout, "monte_carlo_sample") == 0, r.stdout


def test_a_bad_study_stops_the_workflow_before_any_job(tmp_path):
    cfg = _config(distributions={"mass_rel": [0.3, 0.1]})
    (tmp_path / "bad.yaml").write_text(yaml.safe_dump(cfg))
    r = _smk(tmp_path, tmp_path / "bad.yaml", "-n", "--cores", "1")
    assert r.returncode != 0
    lines = [ln for ln in r.stderr.splitlines() if "monte_carlo" in ln]
    assert len(lines) == 1 and "distributions.mass_rel" in lines[0] and "inverted" in lines[0]
    assert "Traceback" not in r.stderr


# ---------------------------------------------------------------------------- the benchmark
def test_bench_mc_flags_are_checked_and_the_table_states_the_projection(capsys):
    from fxsmc.bench_mc import mc_table
    from fxsmc.cli import main

    for argv in (["bench", "--mc-samples", "0"], ["bench", "--no-mc", "--mc-samples", "3"]):
        assert main(argv) == 2
        assert "--mc-samples" in capsys.readouterr().err
    res = {"mc_samples_timed": 6, "mc_samples_per_hour_1core": 900.0,
           "mc_samples_per_hour_2core": 1800.0, "mc_kb_per_sample": 2.5,
           "mc_cpu_s_per_sample": 4.0,
           "mc_projection_10000": {"samples": 30000, "laws": ["FxNTSMC"], "params": ["paper"],
                                   "hours_2core": 30000 / 1800.0, "disk_mb": 75.0}}
    text = "\n".join(mc_table(res))
    assert "900 samples/h on 1 core" in text and "1800 on 2 cores" in text
    assert "16.7 h on 2 cores and 75 MB" in text and "900 samples/h per idle core" in text
    assert mc_table({}) == []


def test_on_path_samples_start_on_the_scenarios_own_branch():
    """ic on-path: the drawn offsets are added to the on-path state of the branch the run
    tracks, not to the default branch's (that would be a 3 rad error, not the drawn one)."""
    from cosim.parts import reference_for

    cfg = _config(ic="on-path", distributions={"ic_offset_rad": [0.05, 0.1]})
    cfg["defaults"]["ik_branch"] = "front-down"
    scenario, sample = sample_scenario(study_from_config(cfg).job_spec("FxNTSMC", "paper", 0))
    on_path = np.asarray(reference_for(scenario, arm_for(scenario)).on_path_initial_state())
    offset = np.asarray(scenario.q0_rad) - on_path
    assert np.allclose(offset, sample.ic_offset_rad, rtol=0, atol=1e-12)
    assert np.all((offset >= 0.05 - 1e-12) & (offset <= 0.1 + 1e-12))


def test_a_scenario_problem_names_the_study_once():
    cfg = _config()
    cfg["defaults"]["robot"] = "arm6"  # the circle needs the Table 2 arm (a Scenario's rule)
    text = "; ".join(study_problems(cfg))
    assert "studies.monte_carlo" in text and "studies.monte_carlo.studies" not in text


def test_a_run_too_short_for_the_window_stops_the_workflow(tmp_path):
    """2.001 s passes `duration > 2 s` but records its last step at 2.000 s: one sample in
    the window, so every job would fail in its metrics; the workflow says so up front."""
    cfg = _config()
    cfg["defaults"]["duration_s"] = 2.001
    (tmp_path / "short.yaml").write_text(yaml.safe_dump(cfg))
    r = _smk(tmp_path, tmp_path / "short.yaml", "-n", "--cores", "1")
    assert r.returncode != 0 and "Traceback" not in r.stderr
    assert "studies.monte_carlo.duration_s: 2.001 s is too short" in r.stderr


# ------------------------------------------- issue 25, item 2: a variation has its own label
def test_a_laws_gains_name_its_samples_folder_and_the_paper_keeps_its_own():
    from controllers import named_params

    plain = study_from_config(_config(laws=["FxNTSMC", "NFTSMC2"]))
    cfg = _config(laws=["FxNTSMC", "NFTSMC2"])
    cfg["gains"] = {"NFTSMC2": {"K2": 6}}
    varied = study_from_config(cfg)
    files = {str(p) for p in varied.sample_files("results")}
    assert "results/monte_carlo/NFTSMC2/paper-K26/sample00000.json" in files
    assert "results/monte_carlo/FxNTSMC/paper/sample00000.json" in files
    assert not any("/NFTSMC2/paper/" in f for f in files)  # never the paper's folder
    spec = varied.job_spec("NFTSMC2", "paper-K26", 1)
    assert spec["params"] == "paper" and spec["label"] == "paper-K26"
    assert spec["param_overrides"] == {"K2": 6}
    assert sample_scenario(spec)[0].param_overrides == {"K2": 6.0}
    # the paper's own sets: the paths and the specs (hence the jobs) they always had
    assert [str(p) for p in plain.sample_files("results")] == [
        f"results/monte_carlo/{law}/paper/sample{i:05d}.json"
        for law in ("FxNTSMC", "NFTSMC2") for i in range(3)]
    assert set(plain.job_spec("NFTSMC2", "paper", 1)) == {
        "law", "params", "sample", "seed", "uncertainty_scale", "ic", "distributions",
        "defaults", "param_overrides"}
    # reverting the gain (to the set's own value) finds the paper's samples again
    cfg["gains"] = {"NFTSMC2": {"K2": named_params("NFTSMC2", "paper").as_dict()["K2"]}}
    back = study_from_config(cfg)
    assert back.sample_files("results") == plain.sample_files("results")
    assert back.job_spec("NFTSMC2", "paper", 1) == plain.job_spec("NFTSMC2", "paper", 1)


def test_a_variation_writes_beside_the_paper_and_reverting_reruns_nothing(tmp_path):
    """The workflow: the paper's samples, then NFTSMC2 with K2 = 6 (its own folder and label
    in the sample file and in monte_carlo.csv; the paper's files untouched), then the gain
    reverted: no sample job is planned."""
    cfg = _config(laws=["NFTSMC2"], samples=1)
    cfg["defaults"] = {"duration_s": 2.1, "via": "python"}
    path = tmp_path / "mc.yaml"
    path.write_text(yaml.safe_dump(cfg))
    table = "results/tables/monte_carlo.csv"
    r = _smk(tmp_path, path, "--cores", "1", "monte_carlo", table)
    assert r.returncode == 0, r.stderr[-3000:]
    paper = tmp_path / "results/monte_carlo/NFTSMC2/paper/sample00000.json"
    before = paper.read_bytes()
    r = _smk(tmp_path, path, "--cores", "1", "monte_carlo", table,
             "--config", 'gains={"NFTSMC2": {"K2": 6}}')
    assert r.returncode == 0, r.stderr[-3000:]
    assert paper.read_bytes() == before
    doc = json.loads((tmp_path / "results/monte_carlo/NFTSMC2/paper-K26/sample00000.json")
                     .read_text())
    assert (doc["params"], doc["param_set"], doc["param_overrides"]) == (
        "paper-K26", "paper", {"K2": 6})
    assert doc["metrics"] != json.loads(before)["metrics"]  # another law, other numbers
    import pandas as pd

    rows = pd.read_csv(tmp_path / table)
    assert list(zip(rows["params"], rows["param_set"], strict=True)) == [("paper-K26", "paper")]
    r = _smk(tmp_path, path, "--cores", "1", "-n", "monte_carlo", table)
    assert r.returncode == 0, r.stderr[-3000:]
    assert _jobs(r.stdout, "monte_carlo_sample") == _jobs(r.stdout, "monte_carlo_batch") == 0
