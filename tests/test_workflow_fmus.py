"""The workflow ships every law's FMU twice: FMI 2.0 at results/fmus/<Law>.fmu (what the runs
use, the contract path) and FMI 3.0 at results/fmus/fmi3/<Law>.fmu, each validated, all in
the default target (issue 11, item 5)."""

from __future__ import annotations

import subprocess
import zipfile
from pathlib import Path

import pytest
from lxml import etree

from cosim.sweep import expand, load_config
from tests.workflow_plan import planned_outputs, snakemake

REPO = Path(__file__).resolve().parents[1]


def _smk(cwd: Path, config: Path, *args: str) -> subprocess.CompletedProcess:
    """Snakemake on the checkout's Snakefile in `cwd` (a dry run: once per session,
    tests/workflow_plan.py)."""
    return snakemake(["--snakefile", str(REPO / "Snakefile"), "--directory", str(cwd), *args,
                      "--configfile", str(config)], cwd=cwd)


def _planned_outputs(out: str) -> dict[str, set[str]]:
    """rule -> its jobs' outputs, from a dry run's job blocks."""
    return {rule: set(outs) for rule, outs in planned_outputs(out).items()}


@pytest.mark.parametrize("config", ["smoke.yaml", "config.yaml"])
def test_the_default_target_builds_and_validates_both_versions_of_every_law(tmp_path, config):
    path = REPO / "workflows" / config
    cfg = load_config(path)
    res = cfg["results"]
    laws = sorted({r.law for r in expand(cfg).values()})
    r = _smk(tmp_path, path, "-n")
    assert r.returncode == 0, r.stderr
    jobs = _planned_outputs(r.stdout + r.stderr)
    assert jobs["fmu"] == {f"{res}/fmus/{law}.fmu" for law in laws}       # unchanged paths
    assert jobs["validate_fmu"] == {f"{res}/fmus/{law}.validation.txt" for law in laws}
    assert jobs["fmu_fmi3"] == {f"{res}/fmus/fmi3/{law}.fmu" for law in laws}
    assert jobs["validate_fmu_fmi3"] == {f"{res}/fmus/fmi3/{law}.validation.txt"
                                         for law in laws}
    assert "report" in jobs and "all" in jobs


def _planned_jobs(out: str) -> list[tuple[str, list[str], list[str]]]:
    """(rule, inputs, outputs) of every job of a dry run's 'rule X:' blocks."""
    jobs, rule, inputs = [], None, []
    for line in out.splitlines():
        head = line.strip()
        if head.startswith(("rule ", "localrule ")) and head.endswith(":"):
            rule, inputs = head.split()[1][:-1], []
        elif rule is not None and head.startswith("input:"):
            inputs = [p.strip() for p in head[len("input:"):].split(",")]
        elif rule is not None and head.startswith("output:"):
            jobs.append((rule, inputs, [p.strip() for p in head[len("output:"):].split(",")]))
            rule = None
    return jobs


def test_each_simulating_job_waits_for_its_own_laws_fmi2_build_only(tmp_path):
    """The default DAG (issue 22, item 3): a run batch, a Monte Carlo batch and a system
    job each take one law's FMU, their own law's FMI 2.0 one and its validation, never
    another law's or an FMI 3.0 one; so every law's runs start as soon as its own FMU is
    validated, and the FMI 3.0 builds are on no run's path (the system runs take the
    system's files, built from the law's FMI 2.0 FMU)."""
    path = REPO / "workflows" / "config.yaml"
    res = load_config(path)["results"]
    r = _smk(tmp_path, path, "-n")
    assert r.returncode == 0, r.stderr
    checked = set()
    for rule, inputs, outputs in _planned_jobs(r.stdout + r.stderr):
        top = outputs[0].removeprefix(f"{res}/").split("/")
        if top[0] not in ("runs", "monte_carlo", "system") or rule == "system_table":
            continue
        law = top[1]
        # a job that simulates several laws (the reference plant's d = 1 runs of the
        # implementation study, one job for its cases) takes exactly those laws' FMUs
        job_laws = sorted({o.removeprefix(f"{res}/").split("/")[1] for o in outputs})
        fmus = sorted(p for p in inputs if p.startswith(f"{res}/fmus/"))
        own = sorted(f"{res}/fmus/{x}{ext}" for x in job_laws
                     for ext in (".fmu", ".validation.txt"))
        assert fmus == ([] if rule == "system_runs" else own), (rule, outputs[0], fmus)
        checked.add(rule if not rule.startswith("simulate_") else f"simulate: {law}")
    laws = {r.law for r in expand(load_config(path)).values()}
    assert checked == {"monte_carlo_batch", "system_build", "system_master", "system_runs",
                       "implementation_reference_delay",
                       *(f"simulate: {law}" for law in laws)}


def test_the_report_needs_every_fmu_validation():
    """The report rule waits for both versions' validations (its provenance lists them)."""
    smk = (REPO / "workflows/rules/report.smk").read_text()
    block = smk[smk.index("rule report:"):smk.index("output:", smk.index("rule report:"))]
    assert "fmus=list(FMU_VALIDATIONS.values())" in block
    assert "list(FMU_VALIDATIONS.values())" in (REPO / "Snakefile").read_text()


def test_both_versions_build_and_validate_through_the_workflow(tmp_path):
    config = REPO / "workflows/smoke.yaml"
    rel = load_config(config)["results"]
    res = tmp_path / rel
    targets = [f"{rel}/fmus/NFTSMC2.validation.txt", f"{rel}/fmus/fmi3/NFTSMC2.validation.txt"]
    r = _smk(tmp_path, config, "--cores", "2", *targets)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    for version, folder in (("2.0", res / "fmus"), ("3.0", res / "fmus/fmi3")):
        fmu = folder / "NFTSMC2.fmu"
        with zipfile.ZipFile(fmu) as zf:
            md = etree.fromstring(zf.read("modelDescription.xml"))
        assert md.get("fmiVersion") == version
        text = (folder / "NFTSMC2.validation.txt").read_text()
        assert f"FMI {version} 'NFTSMC2'" in text and "clean: no problems found" in text
    # FMI 3.0: tau one array variable with a Dimension, not scalars tau[1] ..
    with zipfile.ZipFile(res / "fmus/fmi3/NFTSMC2.fmu") as zf:
        md = etree.fromstring(zf.read("modelDescription.xml"))
    tau = md.find("ModelVariables/Float64[@name='tau']")
    assert tau is not None and tau.find("Dimension") is not None
    assert (res / "logs/fmu/fmi3/NFTSMC2.log").read_text().count("(FMI 3.0)") == 1
    again = _smk(tmp_path, config, "-n", *targets)
    assert "Nothing to be done" in again.stdout + again.stderr

    # the report's provenance lists both, as fmpy and hashlib read the files
    import hashlib

    from fmpy import read_model_description

    from reports.report import fmu_provenance

    rows = {r["file"]: r for r in fmu_provenance(res / "fmus")}
    assert list(rows) == ["fmus/NFTSMC2.fmu", "fmus/fmi3/NFTSMC2.fmu"]
    for name, row in rows.items():
        path = res / name
        md = read_model_description(str(path))
        assert row["fmi_version"] == md.fmiVersion
        assert row["token"] == (md.guid if md.fmiVersion == "2.0" else md.instantiationToken)
        assert row["sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()
        assert row["size"] == f"{path.stat().st_size:,} bytes"
        assert row["validation"] == "clean: no problems found" and row["ok"]
