"""The `implementation` study of workflows/config.yaml: its runs (one axis at a time around
the paper case, the centre once), their paths, the held substep, and that it changes no
other study's run."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest

from cosim.implementation import axis_points, study_rows
from cosim.scenario import Scenario
from cosim.sweep import SweepError, check_config, load_config

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "workflows" / "config.yaml"
SCHEMA = ROOT / "workflows" / "config.schema.yaml"
STUDY = "implementation"
# the issue's axes (issue 23, item 3)
H_MS = (0.5, 1.0, 2.0, 5.0)
DELAYS = (0, 1, 2, 5)
NOISE = ((0.0, 0.0), (1e-5, 1e-3), (1e-4, 1e-2), (1e-3, 1e-1))
COUNTS = (None, 2 ** 20, 2 ** 16, 2 ** 12)
CASES = {("FxNTSMC", "paper"), ("NFTSMC1", "paper"), ("NFTSMC2", "paper"),
         ("FxNTSMC", "equal-gain")}


@pytest.fixture(scope="module")
def config():
    return load_config(CONFIG)


@pytest.fixture(scope="module")
def runs(config):
    return check_config(config, SCHEMA)


def _study(runs):
    return {k: r for k, r in runs.items() if STUDY in r.studies}


def test_the_config_has_the_issues_axes(config):
    spec = config["studies"][STUDY]
    axes = spec["axes"]
    assert tuple(1e3 * h for h in axes["step_s"]) == pytest.approx(H_MS)
    assert tuple(axes["delay_steps"]) == DELAYS
    assert tuple(tuple(p) for p in axes["noise"]) == NOISE
    assert tuple(axes["encoder_counts"]) == COUNTS
    assert spec["substep_s"] == 1e-4


def test_every_other_study_keeps_its_runs(config, runs):
    """Without the study the sweep is today's; with it, the same runs plus the study's own,
    the shared ones (its centre) only gaining the study's name."""
    without = copy.deepcopy(config)
    del without["studies"][STUDY]
    before = check_config(without, SCHEMA)
    assert len(before) == 66
    for key, r in before.items():
        assert runs[key].scenario == r.scenario
        assert tuple(s for s in runs[key].studies if s != STUDY) == r.studies
        assert runs[key].axes == () or STUDY in runs[key].studies
        assert runs[key].scenario.to_dict() == r.scenario.to_dict()  # no effect key added
    new = set(runs) - set(before)
    assert all(runs[k].studies == (STUDY,) for k in new)


def test_one_axis_at_a_time_and_the_centre_once(runs):
    study = _study(runs)
    # 4 cases x (the centre + 3 values on each of 4 axes)
    assert len(study) == len(CASES) * (1 + 4 * 3)
    assert {(r.law, r.scenario.params) for r in study.values()} == CASES
    centre = {k: r for k, r in study.items() if len(r.axes) > 1}
    # the centre is the paper case's run: same path, same scenario, on all four axes
    assert set(centre) == {f"{law}/{pset}/paper/s0.2" for law, pset in CASES}
    for r in centre.values():
        assert "paper_case" in r.studies
        assert [a for _, a, _ in r.axes] == ["step_s", "delay_steps", "noise",
                                             "encoder_counts"]
        assert r.scenario == Scenario(law=r.law, params=r.scenario.params, via="fmu")
    assert sum(len(r.studies) == 1 for r in study.values()) == len(CASES) * 12


def _changed(r, centre):
    a, b = r.scenario.to_dict(), centre.scenario.to_dict()
    return {k: a.get(k) for k in set(a) | set(b) if a.get(k) != b.get(k)}


def test_each_run_changes_only_its_axis(runs):
    study = _study(runs)
    seen = {}
    for r in study.values():
        if len(r.axes) != 1:
            continue
        (_, axis, value), = r.axes
        centre = study[f"{r.law}/{r.scenario.params}/paper/s0.2"]
        changed = _changed(r, centre)
        if axis == "step_s":
            # h, with the plant's substep held at 0.1 ms: h / 0.1 ms plant steps
            assert changed == {"step_s": value, "substep_s": 1e-4,
                               "substeps": round(value / 1e-4)}
            assert r.scenario.substeps * 1e-4 == pytest.approx(r.scenario.step_s, rel=1e-12)
        elif axis == "delay_steps":
            assert changed == {"delay_steps": value}
        elif axis == "noise":
            assert changed == {"noise_q": value[0], "noise_dq": value[1]}
        else:
            assert changed == {"encoder_counts": value}
        seen.setdefault(axis, set()).add(value)
    assert sorted(1e3 * h for h in seen["step_s"]) == pytest.approx([0.5, 2.0, 5.0])
    assert seen["delay_steps"] == {1, 2, 5}
    assert seen["noise"] == set(NOISE[1:])
    assert seen["encoder_counts"] == set(COUNTS[1:])


def test_paths_name_the_effect(runs):
    keys = set(_study(runs))
    for key in ("FxNTSMC/paper-step_s0.0005-substep_s0.0001/paper/s0.2",
                "NFTSMC2/paper-step_s0.005-substep_s0.0001/paper/s0.2",
                "NFTSMC1/paper-delay_steps1/paper/s0.2",
                "FxNTSMC/equal-gain-delay_steps5/paper/s0.2",
                "FxNTSMC/paper-noise_q1e-05-noise_dq0.001/paper/s0.2",
                "NFTSMC1/paper-noise_q0.001-noise_dq0.1/paper/s0.2",
                "FxNTSMC/paper-encoder_counts4096/paper/s0.2",
                "NFTSMC2/paper-encoder_counts1048576/paper/s0.2"):
        assert key in keys
    assert not any(k.startswith(("NFTSMC1/equal-gain", "NFTSMC2/equal-gain", "CTC/"))
                   for k in keys)


def test_study_rows_put_the_centre_on_every_axis(runs):
    rows = study_rows(runs, "results")
    assert len(rows) == len(CASES) * 4 * 4
    for law, pset in CASES:
        for axis in ("step_s", "delay_steps", "noise", "encoder_counts"):
            mine = [r for r in rows if (r["law"], r["set"], r["axis"]) == (law, pset, axis)]
            assert len(mine) == 4
            assert sum(r["metrics"] == f"results/runs/{law}/{pset}/paper/s0.2/metrics.json"
                       for r in mine) == 1


def test_the_substep_is_held_whatever_the_defaults_substeps(config):
    """defaults.substeps 20 (0.05 ms): the study's h points still run 0.1 ms substeps, and
    h = 1 ms is then a run of its own (not the centre, whose substep differs)."""
    spec = {**config["studies"][STUDY]}
    pts = axis_points(spec, {"step_s": 0.001, "substeps": 20})
    h1 = [p for p in pts if p.axis == "step_s" and p.value == 0.001][0]
    assert h1.fields == {"step_s": 0.001, "substep_s": 1e-4}
    cfg = copy.deepcopy(config)
    cfg["defaults"]["substeps"] = 20
    cfg["studies"] = {STUDY: cfg["studies"][STUDY]}
    # the defaults' h is not in the label (cosim.sweep._effects_label), the substep is
    r = check_config(cfg, SCHEMA)["FxNTSMC/paper-substep_s0.0001/paper/s0.2"]
    assert (r.scenario.substeps, r.scenario.substep_s) == (10, 1e-4)


@pytest.mark.parametrize("axes, where", [
    ({"delay_steps": [-1]}, "config studies.implementation.axes.delay_steps.0"),
    ({"delay_steps": [1.5]}, "config studies.implementation.axes.delay_steps.0"),
    ({"noise": [[-1e-4, 0.0]]}, "config studies.implementation.axes.noise.0.0"),
    ({"encoder_counts": [1]}, "config studies.implementation.axes.encoder_counts.0"),
    ({"step_s": [0.00015]}, "studies.implementation.axes.step_s.substep_s"),
    ({"sigma": [1]}, "config studies.implementation.axes.sigma: unknown key"),
])
def test_a_bad_axis_value_is_one_line_naming_it(config, axes, where):
    cfg = copy.deepcopy(config)
    cfg["studies"] = {STUDY: {**cfg["studies"][STUDY], "axes": axes}}
    with pytest.raises(SweepError) as exc:
        check_config(cfg, SCHEMA)
    assert len(exc.value.problems) == 1, exc.value.problems
    assert exc.value.problems[0].startswith(where), exc.value.problems


def test_axes_from_the_command_line_are_typed():
    """--config 'studies={"implementation": {"axes": {...}}}' arrives as strings (null too)."""
    from cosim.sweep import workflow_config

    over = {"only_studies": "implementation", "studies": {STUDY: {"axes": {
        "delay_steps": ["0", "3"], "encoder_counts": ["null", "4096"],
        "noise": [["0", "0"], ["1e-4", "1e-2"]]}}}}
    cfg = workflow_config(CONFIG, [], over, SCHEMA)
    axes = cfg["studies"][STUDY]["axes"]
    assert {k: axes[k] for k in over["studies"][STUDY]["axes"]} == {
        "delay_steps": [0, 3], "encoder_counts": [None, 4096], "noise": [[0, 0], [1e-4, 1e-2]]}
    assert len(axes["step_s"]) == 4  # a mapping merges key by key: the h axis stays
    keys = set(check_config(cfg, SCHEMA))
    assert {"NFTSMC1/paper-delay_steps3/paper/s0.2",
            "FxNTSMC/equal-gain-encoder_counts4096/paper/s0.2",
            "NFTSMC2/paper/paper/s0.2"} <= keys and len(keys) == 4 * (1 + 3 + 1 + 1 + 1)


def test_the_jacobi_comparison_runs_d1_on_the_reference_plant_beside_the_system(runs):
    """The FMI system's Jacobi run and our master's d = 0 run are on the reference plant
    (results/system/<law>/<set>/, workflows/rules/system.smk): the study's d = 1 run is
    run there once more, on that plant, and nothing else is (d = 0 is the system's)."""
    from dataclasses import replace

    from cosim.implementation import reference_delay_cases

    cases = reference_delay_cases(runs, "results")
    assert {tuple(c.split("/")) for c in cases} == CASES
    for case, c in cases.items():
        law, label = case.split("/")
        assert c["d0"] == f"results/system/{case}/master.metrics.json"
        assert c["jacobi"] == f"results/system/{case}/ssp-jacobi.metrics.json"
        assert c["d1"] == f"results/system/{case}/master-delay_steps1.metrics.json"
        sc = Scenario.from_dict(c["scenario"])
        d1 = runs[f"{law}/{label}-delay_steps1/paper/s0.2"].scenario
        centre = runs[f"{law}/{label}/paper/s0.2"].scenario
        assert centre.plant == d1.plant == "pybullet" and "fmi_system" in runs[
            f"{law}/{label}/paper/s0.2"].studies
        # the study's d = 1 run with the plant of system_master's run (the centre on the
        # reference plant): the same run but for the plant, and the same plant as the
        # Jacobi run's d = 0 but for the delay
        assert sc == replace(d1, plant="reference") and sc.delay_steps == 1
        assert replace(sc, delay_steps=0) == replace(centre, plant="reference")
        assert all(r.scenario != sc for r in runs.values())


def test_without_the_fmi_system_or_on_the_reference_plant_nothing_more_runs(config):
    from cosim.implementation import reference_delay_cases

    alone = copy.deepcopy(config)
    del alone["studies"]["fmi_system"]
    assert reference_delay_cases(check_config(alone, SCHEMA), "results") == {}
    ref = copy.deepcopy(config)
    ref["defaults"]["plant"] = "reference"
    runs = check_config(ref, SCHEMA)
    cases = reference_delay_cases(runs, "results")
    c = cases["NFTSMC2/paper"]
    # the study's own runs are on the Jacobi run's plant: they are the comparison
    assert c["scenario"] is None
    assert c["d0"] == "results/runs/NFTSMC2/paper/paper/s0.2/metrics.json"
    assert c["d1"] == "results/runs/NFTSMC2/paper-delay_steps1/paper/s0.2/metrics.json"
