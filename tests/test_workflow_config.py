"""Which config the workflow runs (issue 12, item 11): the default, or a --configfile
instead of it, then --config merged over that with its values typed per the schema; a bad
config ends in one line per problem naming the config and the key, with no traceback."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest
import yaml

from cosim.sweep import SweepError, deep_merge, expand, load_config, typed, workflow_config
from tests.workflow_plan import snakemake

REPO = Path(__file__).resolve().parents[1]
DEFAULT = REPO / "workflows/config.yaml"
SMOKE = REPO / "workflows/smoke.yaml"
SCHEMA_PATH = REPO / "workflows/config.schema.yaml"
SCHEMA = yaml.safe_load(SCHEMA_PATH.read_text())


def _smk(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    """A dry run of the checkout's Snakefile in `cwd` (once per session,
    tests/workflow_plan.py)."""
    return snakemake(["--snakefile", str(REPO / "Snakefile"), "--directory", str(cwd), "-n",
                      *args], cwd=cwd)


PROFILE_NOTICE = "Using workflow specific profile"  # Snakemake's line for profiles/default


def _problem_lines(r: subprocess.CompletedProcess) -> list[str]:
    """stderr's lines without Snakemake's notice that it read the default profile."""
    return [ln for ln in r.stderr.strip().splitlines() if not ln.startswith(PROFILE_NOTICE)]


def _simulate_jobs(r: subprocess.CompletedProcess) -> int:
    """The runs a dry run plans (each run's recording is an output of its batch's job)."""
    import re

    assert "Job stats" in r.stdout + r.stderr, r.stdout + r.stderr
    return len(set(re.findall(r"[^\s,]+/run\.mcap", r.stdout)))


def test_deep_merge_merges_mappings_and_replaces_the_rest():
    base = {"a": {"x": 1, "y": [1, 2]}, "b": 2}
    assert deep_merge(base, {"a": {"y": [3]}, "c": 4}) == {"a": {"x": 1, "y": [3]}, "b": 2,
                                                           "c": 4}
    assert base == {"a": {"x": 1, "y": [1, 2]}, "b": 2}  # not modified


def test_values_are_typed_as_the_schema_says():
    # as Snakemake hands over --config 'defaults={...}' 'studies={...}': strings throughout
    raw = {"defaults": {"substeps": "5", "duration_s": "2.5", "step_s": "1e-3", "seed": "7",
                        "plant": "reference"},
           "gains": {"NFTSMC2": {"K2": "6"}},
           "initial_conditions": {"e": {"offset_rad": ["0.1", "-0.2", "3"]}},
           "studies": {"s": {"scales": ["0.1", "0.2"], "laws": ["FxNTSMC"]}},
           "results": 5}
    got = typed(raw, SCHEMA, SCHEMA)
    assert got == {"defaults": {"substeps": 5, "duration_s": 2.5, "step_s": 1e-3, "seed": 7,
                                "plant": "reference"},
                   "gains": {"NFTSMC2": {"K2": 6}},
                   "initial_conditions": {"e": {"offset_rad": [0.1, -0.2, 3]}},
                   "studies": {"s": {"scales": [0.1, 0.2], "laws": ["FxNTSMC"]}},
                   "results": "5"}
    assert type(got["defaults"]["substeps"]) is int and type(got["defaults"]["seed"]) is int
    # what does not convert stays, for the schema check to name
    assert typed({"defaults": {"substeps": "five"}}, SCHEMA, SCHEMA) == {
        "defaults": {"substeps": "five"}}


def test_config_alone_merges_over_the_default():
    over = {"recording": {"encoding": "json"}, "defaults": {"substeps": "5"}}
    got = workflow_config(DEFAULT, [], over, SCHEMA_PATH)
    want = load_config(DEFAULT)
    want["recording"]["encoding"] = "json"
    want["defaults"]["substeps"] = 5
    assert got == want


def test_a_configfile_replaces_the_default(tmp_path):
    assert workflow_config(DEFAULT, [SMOKE], {}, SCHEMA_PATH) == load_config(SMOKE)
    extra = tmp_path / "extra.yaml"
    extra.write_text(yaml.safe_dump({"defaults": {"duration_s": 1.0}}))
    got = workflow_config(DEFAULT, [SMOKE, extra], {"recording": {"encoding": "ros1"}},
                          SCHEMA_PATH)
    want = load_config(SMOKE)
    want["defaults"]["duration_s"] = 1.0
    want["recording"] = {"encoding": "ros1"}
    assert got == want and set(got["studies"]) == {"paper_case"}


def test_a_configfile_that_is_not_a_mapping_is_one_problem(tmp_path):
    bad = tmp_path / "list.yaml"
    bad.write_text("- 1\n- 2\n")
    with pytest.raises(SweepError) as info:
        workflow_config(DEFAULT, [bad], {}, SCHEMA_PATH)
    assert info.value.problems == [f"{bad}: not a mapping of config keys (got list)"]


def test_nested_config_without_configfile_keeps_the_default_studies(tmp_path):
    r = _smk("--config", 'recording={"encoding": "ros1"}', 'defaults={"substeps": "5"}',
             cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    # the default studies with 5 substeps (the implementation study's h = 1 ms, whose
    # substep it holds at 0.1 ms, is then a run of its own beside the centre)
    default_runs = expand(deep_merge(load_config(DEFAULT), {"defaults": {"substeps": 5}}))
    assert _simulate_jobs(r) == len(default_runs) > 2


def test_config_over_a_configfile_does_not_bring_the_default_back(tmp_path):
    r = _smk("--configfile", str(SMOKE), "--config", 'defaults={"duration_s": "1.5"}',
             cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert _simulate_jobs(r) == len(expand(load_config(SMOKE))) == 2


@pytest.mark.parametrize("args, key", [
    (["--config", 'defaults={"substeps": "x"}'], "defaults.substeps"),
    (["--config", 'recording={"encoding": "ros2"}'], "recording.encoding"),
    (["--configfile", "BAD"], "studies.paper_case"),
])
def test_a_bad_config_is_one_line_naming_the_config_and_the_key(tmp_path, args, key):
    if "BAD" in args:
        cfg = yaml.safe_load(SMOKE.read_text())
        cfg["studies"]["paper_case"]["ics"] = ["nowhere"]
        bad = tmp_path / "bad.yaml"
        bad.write_text(yaml.safe_dump(cfg))
        args = [str(bad) if a == "BAD" else a for a in args]
        source = "bad.yaml"
    else:
        source = "workflows/config.yaml + --config"
    r = _smk(*args, cwd=tmp_path)
    assert r.returncode != 0
    lines = _problem_lines(r)
    assert len(lines) == 1, r.stderr
    assert source in lines[0] and key in lines[0], lines[0]
    assert "Traceback" not in r.stdout + r.stderr and 'File "' not in r.stderr
    assert not (tmp_path / "results").exists()


@pytest.mark.xfail(strict=True, reason=(
    "Snakemake 9.27 loads --configfile in its command line, before the Snakefile is read, "
    "and opens the file outside the try block meant to turn a missing file into one line "
    "(snakemake/common/configfile.py), so the workflow never sees a misspelt name; this "
    "xpasses, and then fails as strict, once Snakemake reports it in one line"))
def test_a_misspelt_configfile_is_one_line(tmp_path):
    r = _smk("--configfile", "workflows/smoke.yml", cwd=tmp_path)
    assert r.returncode != 0
    assert "Traceback" not in r.stderr and "smoke.yml" in _problem_lines(r)[-1]
    assert len(_problem_lines(r)) == 1


# ------------------------------------------------------ issue 25, item 4: config mistakes


@pytest.mark.parametrize("config, key, hint", [
    ('studies={"montecarlo": {"samples": 5}}', "studies.montecarlo", "studies.monte_carlo"),
    ('gains={"FxNTSMC": {"BB": 1}}', "gains.FxNTSMC.BB", "did you mean B?"),
    ("duration_s=5", "config duration_s", "defaults.duration_s"),
    ('defaults={"duraton_s": 5}', "defaults.duraton_s", "did you mean duration_s?"),
    ("only_studies=paper_case,montecarlo", "only_studies", "did you mean monte_carlo?"),
    ('studies={"paper_case": {"laws": ["Fxntsmc"]}}', "studies.paper_case.laws.0",
     "did you mean FxNTSMC?"),
], ids=["study", "gain", "nested-key", "key", "only_studies", "law"])
def test_a_config_mistake_is_one_line_with_the_nearest_name(tmp_path, config, key, hint):
    """The issue's commands: one line each (not five schema lines for a misspelt study, not
    one per study for a bad gain), naming the key and the nearest valid name."""
    r = _smk("--config", config, cwd=tmp_path)
    assert r.returncode != 0
    lines = _problem_lines(r)
    assert len(lines) == 1, r.stderr
    assert key in lines[0] and hint in lines[0], lines[0]
    assert "Traceback" not in r.stdout + r.stderr
    assert not (tmp_path / "results").exists()


@pytest.mark.xfail(strict=True, reason=(
    "Snakemake 9.27 refuses a dotted --config key in its command line (snakemake/cli.py "
    "parse_config: 'Config entry must start with a valid identifier', a ValueError with its "
    "traceback) before the Snakefile is read; the README gives the form that works, "
    "--config 'defaults={\"duration_s\": 5}'. This xpasses once Snakemake takes it"))
def test_a_dotted_config_key_is_one_line(tmp_path):
    r = _smk("--config", "defaults.duration_s=5", cwd=tmp_path)
    assert "Traceback" not in r.stdout + r.stderr and len(_problem_lines(r)) <= 1


def _studies(overrides: dict) -> set[str]:
    cfg = workflow_config(DEFAULT, [], overrides, SCHEMA_PATH)
    return set(cfg["studies"])


def test_null_switches_a_study_off_and_only_studies_keeps_those_named():
    every = set(load_config(DEFAULT)["studies"])
    # as Snakemake hands over --config 'studies={"beta": null}': the string "null"
    assert _studies({"studies": {"beta": "null"}}) == every - {"beta"}
    assert _studies({"only_studies": "paper_case,monte_carlo"}) == {"paper_case", "monte_carlo"}
    assert _studies({"only_studies": ["uncertainty"]}) == {"uncertainty"}
    runs = expand(workflow_config(DEFAULT, [], {"studies": {"beta": "null"}}, SCHEMA_PATH))
    full = expand(load_config(DEFAULT))
    beta_only = {k for k, r in full.items() if r.studies == ("beta",)}
    assert beta_only and set(runs) == set(full) - beta_only
    with pytest.raises(SweepError) as exc:
        _studies({"only_studies": ["beta"], "studies": {"beta": "null"}})
    assert exc.value.problems == ["config only_studies: 'beta' is switched off (null)"]
    with pytest.raises(SweepError) as exc:
        _studies({"studies": {s: "null" for s in every}})
    assert len(exc.value.problems) == 1 and "nothing to run" in exc.value.problems[0]


def test_only_some_studies_dry_run(tmp_path):
    """The README's way to run a subset: the Monte Carlo study alone (no runs, so no Table 4
    and no report: its own tables and figures), and a study of runs without the paper case
    (the report without Figures 3-8)."""
    r = _smk("--config", "only_studies=monte_carlo", cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    out = r.stdout + r.stderr
    assert "monte_carlo_batch" in out and "rule simulate_" not in out
    assert "results/tables/monte_carlo_summary.csv" in out and "table4.csv" not in out
    r = _smk("--config", "only_studies=uncertainty", cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    study = load_config(REPO / "workflows/config.yaml")["studies"]["uncertainty"]
    assert _simulate_jobs(r) == len(study["laws"]) * len(study["scales"])  # one IC, one set
    out = r.stdout + r.stderr
    assert "rule report:" in out and "rule paper_figures:" not in out


def test_the_removed_seed_key_reads_old_files_and_refuses_a_value_that_did_nothing():
    """`seed` was a scenario key nothing read: seed 0 (what every recording and config had
    unless set) is dropped, so old recordings and configs still load into the same scenario;
    any other seed is refused, naming the key, rather than rerunning every run unchanged."""
    from cosim.scenario import Scenario, ScenarioError

    old = dict(Scenario(duration_s=2.0).to_dict(), seed=0)
    assert Scenario.from_dict(old) == Scenario(duration_s=2.0)
    assert "seed" not in Scenario().to_dict()
    with pytest.raises(ScenarioError, match=r"^defaults\.seed: 5 has no effect"):
        Scenario.from_dict(dict(old, seed=5), where="defaults")
    config = load_config(SMOKE)
    expand(deep_merge(config, {"defaults": {"seed": 0}}))
    with pytest.raises(SweepError) as exc:
        expand(deep_merge(config, {"defaults": {"seed": 5}}))
    # once, as the key the user wrote, not once per study
    assert [p for p in exc.value.problems if "seed" in p] == [
        p for p in exc.value.problems if p.startswith("defaults.seed: 5 has no effect")]
    assert len([p for p in exc.value.problems if "seed" in p]) == 1
