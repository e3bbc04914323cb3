"""A user's law from an installed package, with no edit to the project (issue 24, item 2).

The toy PD law of tests/plugin_law/toy_pd_law.py goes into a temporary directory as a
package with its distribution metadata and an entry point `ToyPD = toy_pd_law:ToyPDParams`
in the group `fxsmc.laws`; every command runs in a fresh interpreter with that directory on
its path, as an installed package would be. Checked: the CLI lists it, its FMU builds and
validates (ours and fmpy's), `fxsmc run` runs it in process and through the FMU with the
same torques, and the workflow's config check accepts its name and refuses a bad parameter.
And the whole workflow on a config of the user's (slow: .ci/run): FMUs, runs, Table 4, the
figures and the report with the law in them, nothing left to do after, an edit of the law
redoing its own jobs only, the checkout unchanged.
"""

from __future__ import annotations

import json
import os
import shlex
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from tests.workflow_plan import planned_outputs

REPO = Path(__file__).resolve().parents[1]
CLI = "from fxsmc.cli import main; raise SystemExit(main())"


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("site")
    shutil.copy(REPO / "tests/plugin_law/toy_pd_law.py", root / "toy_pd_law.py")
    info = root / "toy_pd_law-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: toy-pd-law\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[fxsmc.laws]\nToyPD = toy_pd_law:ToyPDParams\n")
    return root


def _py(site: Path, *args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(site), str(REPO)]))
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, cwd=cwd,
                          env=env, timeout=600)


# The commands of ARCHITECTURE.md's "Adding a control law", step 3, as the tests run them
# (`fxsmc` is the installed entry point; here the same main() in a fresh interpreter).
GUIDE_CLI = [
    "fxsmc run --help",
    "fxsmc fmu build --law ToyPD --out fmu",
    "fxsmc fmu validate fmu/ToyPD.fmu",
    "fxsmc run --law ToyPD --duration 0.5 --via python --out python.mcap",
    "fxsmc run --law ToyPD --duration 0.5 --via fmu --fmu fmu/ToyPD.fmu --out fmu.mcap",
    "fxsmc metrics --window 0.1,0.5 python.mcap",
    "fxsmc metrics --window 0.1,0.5 fmu.mcap",
]


def test_an_installed_law_goes_through_the_cli_the_fmu_and_a_run(site, tmp_path):
    out = {}
    for line in GUIDE_CLI:
        r = _py(site, "-c", CLI, *shlex.split(line)[1:], cwd=tmp_path)
        assert r.returncode == 0, (line, r.stdout + r.stderr)
        out[line] = r.stdout
    help_text, _build, validation, _py_run, _fmu_run, *metrics = out.values()
    assert "ToyPD" in help_text and "clean: no problems found" in validation
    fmu = tmp_path / "fmu/ToyPD.fmu"
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(fmu)) == []
    # the generated C names where the law comes from: the plug-in's own module
    with zipfile.ZipFile(fmu) as z:
        header = z.read("sources/ToyPD.c").decode()[:600]
    assert "toy_pd_law.build, toy_pd_law.ToyPDParams" in header, header
    assert "controllers/" not in header, header
    python, via_fmu = (json.loads(m) for m in metrics)
    assert python["law"] == "ToyPD" and python["status"] == "completed"
    assert via_fmu["peak_tau"] == python["peak_tau"]
    assert via_fmu["rmse_e1"] == python["rmse_e1"]


PROBE = r'''
import json, sys
from cosim.sweep import SweepError, check_config
good = {"results": "r", "defaults": {"duration_s": 0.3}, "gains": {"ToyPD": {"Kp": 300.0}},
        "studies": {"a": {"laws": ["ToyPD", "CTC"], "params": ["paper"], "ics": ["paper"],
                          "scales": [0.2]}}}
runs = sorted(check_config(good, sys.argv[1]))
bad = dict(good, gains={"ToyPD": {"Kp": -1.0}})
try:
    check_config(bad, sys.argv[1])
    problems = []
except SweepError as exc:
    problems = exc.problems
print(json.dumps({"runs": runs, "problems": problems}))
'''


def test_the_workflow_config_accepts_its_name_and_checks_its_parameters(site, tmp_path):
    r = _py(site, "-c", PROBE, str(REPO / "workflows/config.schema.yaml"), cwd=REPO)
    assert r.returncode == 0, r.stderr
    got = json.loads(r.stdout.splitlines()[-1])
    assert got["runs"] == ["CTC/paper/paper/s0.2", "ToyPD/paper-Kp300/paper/s0.2"]
    assert any("gains.ToyPD.Kp: Kp = -1" in p for p in got["problems"]), got["problems"]


def test_the_fmi_system_and_jacobi_jobs_of_a_plugin_law_have_its_code_as_input(site, tmp_path):
    """A plug-in law in the implementation and fmi_system studies: its module is an input of
    the jobs that run or bind it (system_build, system_master, implementation_reference_delay
    beside the batches), so that editing it reruns them."""
    (tmp_path / "mine.yaml").write_text(
        "results: results\n"
        "defaults: {duration_s: 0.5, step_s: 0.001, substeps: 10, plant: pybullet, via: fmu}\n"
        "studies:\n"
        "  implementation: {laws: [ToyPD], params: [paper], ics: [paper], scales: [0.2],\n"
        "                   axes: {delay_steps: [0, 1]}}\n"
        "  fmi_system: {laws: [ToyPD], params: [paper], ics: [paper], scales: [0.2]}\n")
    r = _py(site, "-m", "snakemake", "-n", "--snakefile", str(REPO / "Snakefile"),
            "--directory", str(tmp_path), "--configfile", "mine.yaml", "--cores", "1",
            cwd=tmp_path)
    assert r.returncode == 0, (r.stdout + r.stderr)[-3000:]
    inputs, rule = {}, None  # rule -> the input files of its planned jobs
    for line in r.stdout.splitlines():
        head = line.strip()
        if head.startswith(("rule ", "localrule ")) and head.endswith(":"):
            rule = head.split()[1][:-1]
        elif rule and head.startswith("input:"):
            inputs.setdefault(rule, set()).update(
                o.strip() for o in head[len("input:"):].split(","))
    law = str(site / "toy_pd_law.py")
    for rule in ("system_build", "system_master", "implementation_reference_delay",
                 "simulate_ToyPD_paper_effects_delay_steps"):
        assert any(os.path.realpath(f) == os.path.realpath(law) for f in inputs[rule]), (
            rule, sorted(inputs.get(rule, ())))


PLUGIN_CONFIG = """\
# two short runs of the plug-in law beside one of a paper law
results: results/plugin
figures: {dpi: 50, clip_s: 0.5}
defaults: {duration_s: 1.5, step_s: 0.001, substeps: 10, plant: pybullet, via: fmu}
gains: {ToyPD: {Kd: 50.0}}
studies:
  paper_case: {laws: [ToyPD, FxNTSMC], params: [paper], ics: [paper], scales: [0.2]}
  uncertainty: {laws: [ToyPD], params: [paper], ics: [paper], scales: [0.4]}
"""

# Step 5 of the guide: the workflow of the checkout ($FXSMC) on the user's config, in the
# user's folder (the working directory), then a dry run.
GUIDE_WORKFLOW = [
    "snakemake --snakefile $FXSMC/Snakefile --directory . --configfile mine.yaml --cores 2",
    "snakemake --snakefile $FXSMC/Snakefile --directory . --configfile mine.yaml -n",
]

STYLE_PROBE = r'''
import json
from reports import figures as F
print(json.dumps({law: F.COLORS[law] for law in ("ToyPD", "FxNTSMC", "NFTSMC1", "NFTSMC2",
                                                   "CTC")}))
'''


def _tracked_state() -> str:
    return subprocess.run(["git", "status", "--porcelain"], cwd=REPO, capture_output=True,
                          text=True, check=True).stdout


@pytest.mark.slow  # a whole workflow (four FMU builds, three runs, figures, report): .ci/run
def test_an_installed_law_goes_through_the_whole_workflow_and_its_report(site, tmp_path):
    """The README's workflow on a config of the user's, with the plug-in installed and the
    repository untouched: FMUs built and validated, runs recorded, Table 4 with the law's
    row, the figures and the report naming it in its own colour; a second run does nothing."""
    before = _tracked_state()
    (tmp_path / "mine.yaml").write_text(PLUGIN_CONFIG)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(site), str(REPO)]))

    def snakemake(line: str) -> subprocess.CompletedProcess:
        args = shlex.split(line.replace("$FXSMC", str(REPO)))[1:]
        return subprocess.run([sys.executable, "-m", "snakemake", *args], capture_output=True,
                              text=True, cwd=tmp_path, env=env, timeout=1800)

    run, dry = GUIDE_WORKFLOW
    r = snakemake(run)
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-4000:]
    res = tmp_path / "results/plugin"
    for version in ("", "fmi3/"):
        assert "clean: no problems found" in (
            res / f"fmus/{version}ToyPD.validation.txt").read_text()
    runs = {"ToyPD/paper-Kd50/paper/s0.2", "ToyPD/paper-Kd50/paper/s0.4",
            "FxNTSMC/paper/paper/s0.2"}
    for key in runs:
        assert (res / f"runs/{key}/run.mcap").stat().st_size > 0
        m = json.loads((res / f"runs/{key}/metrics.json").read_text())
        assert m["status"] == "completed" and m["law"] == key.split("/")[0]
    import pandas as pd

    table = pd.read_csv(res / "tables/table4.csv")
    contract = ["law", "params", "ic", "scale", "rmse_ex", "rmse_ey", "rmse_ez", "rmse_e1",
                "rmse_e2", "rmse_e3"]
    assert list(table.columns[:len(contract)]) == contract
    assert {f"{r.law}/{r.params}/{r.ic}/s{r.scale:g}" for r in table.itertuples()} == runs
    toy = table[table.law == "ToyPD"]
    assert len(toy) == 2 and set(toy.params) == {"paper-Kd50"}
    assert toy.rmse_e1.notna().all() and (toy.peak_tau_1 > 0).all()
    # the recorded metrics are the table's (the same run, read back)
    m = json.loads((res / "runs/ToyPD/paper-Kd50/paper/s0.2/metrics.json").read_text())
    row = toy[toy.scale == 0.2].iloc[0]
    assert (row.rmse_e1, row.peak_tau_1) == (m["rmse_e1"], m["peak_tau"][0])
    md = (res / "tables/table4.md").read_text()
    assert "| ToyPD | paper | not in the paper |" in md and "| ToyPD | ours (paper-Kd50) |" in md
    for name in ("fig5", "fig6", "fig7", "fig8", "rmse_vs_scale"):
        for ext in ("png", "svg"):
            assert (res / f"figures/{name}.{ext}").stat().st_size > 0
    assert "ToyPD" in (res / "figures/fig7.svg").read_text()  # in the legend
    html = (res / "report/report.html").read_text()
    for source in ("not in the paper", "ours, paper-Kd50"):  # its rows of Table 4
        assert f'<td class="l">ToyPD</td><td class="l">{source}</td>' in html
    # its own colour, as the registry derives it in a fresh interpreter with the plug-in
    probe = subprocess.run([sys.executable, "-c", STYLE_PROBE], capture_output=True,
                           text=True, env=env, cwd=tmp_path)
    colors = json.loads(probe.stdout)
    assert colors["ToyPD"] not in {v for k, v in colors.items() if k != "ToyPD"}
    assert f"color: {colors['ToyPD']}; font-weight: 600\">━ ToyPD" in html
    # a second invocation has nothing to do
    again = snakemake(dry)
    assert again.returncode == 0 and "Nothing to be done" in again.stdout + again.stderr, (
        again.stdout[-3000:])
    # the user edits the law: its FMUs and runs are planned again, the paper law's are not
    # (an edit of the text: Snakemake takes a newer file with the recorded checksum as unchanged)
    law_file = site / "toy_pd_law.py"
    law_file.write_text(law_file.read_text() + "# tuned\n")
    plan = planned_outputs(snakemake(dry).stdout)
    assert {"fmu", "fmu_fmi3"} <= set(plan), plan
    assert sorted(o for o in plan["fmu"] + plan["fmu_fmi3"] if o.endswith(".fmu")) == [
        "results/plugin/fmus/ToyPD.fmu", "results/plugin/fmus/fmi3/ToyPD.fmu"]
    # the runs are batched (rules simulate_<law>_<params>): every planned recording
    runs = [o for rule, outs in plan.items() if rule.startswith("simulate_") for o in outs
            if o.endswith("/run.mcap")]
    assert sorted(o.split("/")[3] + "/" + o.split("/")[6] for o in runs) == [
        "ToyPD/s0.2", "ToyPD/s0.4"], plan
    assert _tracked_state() == before


CONTRACT_PROBE = r'''
import sys
from dataclasses import dataclass, replace
from typing import ClassVar

import toy_pd_law
from controllers import params as P


@dataclass(frozen=True)
class Odd(toy_pd_law.ToyPDParams):
    units: ClassVar[dict[str, str]] = {"Kp": "N.m/rad", "Kd": "N.m.s"}


if sys.argv[1] == "diag":
    Odd.units = toy_pd_law.ToyPDParams.units
    build = toy_pd_law.build
    def renamed(nominal):  # a diagnostic the FMUs have no unit and description for
        f = build(nominal)
        return replace(f, diag_names=("gain[1]", *f.diag_names[1:]))
    toy_pd_law.build = renamed
P.register_law(Odd)
from fxsmc.cli import main
out = sys.argv[2]
raise SystemExit(main(["fmu", "build", "--law", "ToyPD", "--out", out] if sys.argv[3] == "build"
                      else ["run", "--law", "ToyPD", "--via", "fmu", "--duration", "0.1",
                            "--no-progress", "--out", out + "/run.mcap"]))
'''


@pytest.mark.parametrize("command", ["build", "run"])
@pytest.mark.parametrize("broken, named", [("unit", "'N.m/rad'"), ("diag", "gain[1]")])
def test_a_law_outside_the_fmus_contract_is_refused_in_one_line(tmp_path, broken, named,
                                                                 command):
    """A unit fmus/units.py does not define, or a diagnostic fmus/spec.py has no unit for:
    `fxsmc fmu build` and `fxsmc run --via fmu` say which, in one line, exit 2, and write
    nothing."""
    plain = tmp_path / "plain"
    plain.mkdir()
    shutil.copy(REPO / "tests/plugin_law/toy_pd_law.py", plain / "toy_pd_law.py")
    r = _py(plain, "-c", CONTRACT_PROBE, broken, str(tmp_path / "out"), command, cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and named in lines[0] and "ToyPD" in lines[0], r.stderr
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


def _guide() -> str:
    doc = (REPO / "ARCHITECTURE.md").read_text(encoding="utf-8")
    return doc[doc.index("## Adding a control law"):doc.index("## Where a change goes")]


def _blocks(text: str, lang: str) -> list[str]:
    """The fenced blocks of one language, unindented."""
    import re
    import textwrap

    return [textwrap.dedent(b) for b in re.findall(rf"^ *```{lang}\n(.*?)^ *```", text,
                                                     flags=re.M | re.S)]


def test_the_guide_is_what_these_tests_do(site):
    """ARCHITECTURE.md's steps are this file's: the same entry point as the installed
    metadata, the same commands in the same order, the same config."""
    import yaml

    guide = _guide()
    (toml,) = _blocks(guide, "toml")
    installed = (site / "toy_pd_law-0.1.dist-info/entry_points.txt").read_text()
    group, entry = (line for line in installed.splitlines() if line)
    assert toml.splitlines() == [f'[project.entry-points."{group[1:-1]}"]',
                                 entry.replace("= ", '= "') + '"']
    cli, workflow = _blocks(guide, "sh")
    assert cli.splitlines() == GUIDE_CLI
    assert workflow.splitlines() == GUIDE_WORKFLOW
    (config,) = _blocks(guide, "yaml")
    assert config == PLUGIN_CONFIG
    assert yaml.safe_load(config) == yaml.safe_load(PLUGIN_CONFIG)
    # the module it points at is the one the tests install
    assert "`tests/plugin_law/toy_pd_law.py`" in guide
    from controllers.params import ENTRY_POINT_GROUP

    assert group == f"[{ENTRY_POINT_GROUP}]"


@pytest.mark.parametrize("name, value, named", [
    ("Broken", "no_such_module:Params", "no_such_module"),  # a typo, or not installed
    ("Broken", "toy_pd_law:build", "not a LawParams subclass"),  # the wrong object
    ("CTC", "toy_pd_law:ToyPDParams", "registered already"),  # a name the project uses
])
def test_a_broken_entry_point_is_named_and_the_rest_still_works(tmp_path, name, value, named):
    """An installed entry point that cannot give a law: every command still works, says so
    in one warning line naming it, and the name is refused where a law is chosen (exit 2),
    or stays the project's law."""
    root = tmp_path / "site"
    root.mkdir()
    shutil.copy(REPO / "tests/plugin_law/toy_pd_law.py", root / "toy_pd_law.py")
    info = root / "broken-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: broken\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(f"[fxsmc.laws]\n{name} = {value}\n"
                                           "ToyPD = toy_pd_law:ToyPDParams\n")
    r = _py(root, "-c", CLI, "run", "--help", cwd=tmp_path)
    assert r.returncode == 0 and "ToyPD" in r.stdout, r.stderr
    warned = [line for line in r.stderr.splitlines() if line.strip()]
    assert len(warned) == 1 and f"{name} = {value}" in warned[0] and named in warned[0], (
        r.stderr)
    if name == "CTC":  # still the project's computed-torque control
        r = _py(root, "-c", "from controllers.params import PARAM_CLASSES as P; "
                "print(P['CTC'].__module__, P['ToyPD'].__module__)", cwd=tmp_path)
        assert r.stdout.split() == ["controllers.params", "toy_pd_law"], r.stderr
        return
    r = _py(root, "-c", CLI, "run", "--law", name, "--out", "x.mcap", cwd=tmp_path)
    assert r.returncode == 2 and f"invalid choice: '{name}'" in r.stderr, r.stderr
    assert not (tmp_path / "x.mcap").exists()
