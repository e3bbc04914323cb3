"""The workflow reruns a rule when the code it runs changes, and only then (issue 12, item 2).

In a copy of the repository the smoke workflow runs once, with every job's Python traced
(which of the project's files it imported or opened). Then:

- every file a job really used is among its rule's derived code inputs
  (workflows/code_inputs.py: static, over-approximating; the trace: dynamic, a subset);
- editing one file of each kind (a plant C source, a recording module, the paper's values,
  the report template, a law) makes `snakemake -n` plan exactly the jobs that
  `snakemake -n --forcerun <the rules that use it>` plans, i.e. those rules and everything
  downstream of them, and nothing else. --forcerun does not look at code inputs, so the two
  dry runs are independent computations.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
from pathlib import Path

import pytest

from tests.workflow_plan import jobs, snakemake

REPO = Path(__file__).resolve().parents[1]

# Installed into each job's interpreter (PYTHONPATH): at exit, the project files the job
# imported (sys.modules) or opened (audit hook), one per line, in $FXSMC_TRACE_DIR.
SITECUSTOMIZE = '''
import atexit, os, sys

_root = os.environ["FXSMC_TRACE_ROOT"]
_opened = set()
_script = os.path.basename(sys.argv[0]) if sys.argv and sys.argv[0] else ""


def _hook(event, args):
    if event == "open" and isinstance(args[0], (str, bytes, os.PathLike)):
        path = os.fsdecode(args[0])
        _opened.add(os.path.abspath(path))


def _dump():
    used = {getattr(m, "__file__", None) for m in list(sys.modules.values())} | _opened
    used = sorted(p for p in used if p and p.startswith(_root + os.sep))
    rule = _script.split(".")[-2]
    name = os.path.join(os.environ["FXSMC_TRACE_DIR"], f"{rule}.{os.getpid()}.txt")
    with open(name, "w") as fh:
        fh.write("\\n".join(used))


if "/.snakemake/scripts/" in os.path.abspath(sys.argv[0] if sys.argv else ""):
    sys.addaudithook(_hook)
    atexit.register(_dump)
'''

# One file per kind, and the rules that run it (the spec; everything downstream follows).
# The smoke config's runs are two batches (workflows/rules/simulate.smk), one per law.
SIMULATE = {"simulate_FxNTSMC_paper", "simulate_NFTSMC2_paper"}
TOUCHED = {
    "plant/_native_plant.c": SIMULATE,
    "cosim/recording/writer.py": SIMULATE | {"paper_figures", "report"},
    "reports/paper_values.py": {"tables", "study_figures", "report"},
    "reports/templates/report.html.j2": {"report"},
    "controllers/nftsmc2.py": {"fmu", "validate_fmu", "fmu_fmi3", "validate_fmu_fmi3",
                               *SIMULATE, "paper_figures", "study_figures", "report", "urdf"},
}


def _copy_repo(dest: Path) -> None:
    """The repository's files as they are in the work tree (tracked and new, not ignored)."""
    files = subprocess.run(["git", "ls-files", "-z", "--cached", "--others",
                            "--exclude-standard"], cwd=REPO, capture_output=True, check=True)
    for rel in filter(None, files.stdout.decode().split("\0")):
        src = REPO / rel
        if src.is_file():
            (dest / rel).parent.mkdir(parents=True, exist_ok=True)
            (dest / rel).write_bytes(src.read_bytes())


def _smk(copy: Path, *args: str, env: dict | None = None) -> subprocess.CompletedProcess:
    """Snakemake in the copy, importing the copy's code (tests/workflow_plan.py: forked when
    no sitecustomize is on the path)."""
    env = env or dict(os.environ, PYTHONPATH=str(copy))
    return snakemake(["--configfile", "workflows/smoke.yaml", *args], cwd=copy, env=env)


def planned_jobs(out: str) -> set[tuple[str, tuple[str, ...]]]:
    """The jobs of a dry run: (rule, its outputs) for each job block (`all`: no outputs)."""
    return {(job.rule, job.outputs) for job in jobs(out)}


@pytest.fixture(scope="module")
def smoke_copy(tmp_path_factory):
    """A copy of the repository after the smoke workflow, and each job's trace."""
    copy = tmp_path_factory.mktemp("repo")
    _copy_repo(copy)
    site, traces = tmp_path_factory.mktemp("site"), tmp_path_factory.mktemp("traces")
    (site / "sitecustomize.py").write_text(SITECUSTOMIZE)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(site), str(copy)]),
               FXSMC_TRACE_DIR=str(traces), FXSMC_TRACE_ROOT=str(copy))
    r = _smk(copy, "--cores", "2", env=env)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    again = _smk(copy, "-n")
    assert "Nothing to be done" in again.stdout + again.stderr, again.stdout + again.stderr
    return copy, traces


def _code_index(root: Path):
    spec = importlib.util.spec_from_file_location("code_inputs", root / "workflows/code_inputs.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.CodeIndex(root)


def test_every_file_a_job_used_is_a_code_input_of_its_rule(smoke_copy):
    copy, traces = smoke_copy
    index = _code_index(copy)
    packages = {p.parent.name for p in copy.glob("*/__init__.py")}
    seen = set()
    for trace in sorted(traces.glob("*.txt")):
        script = trace.name.split(".")[0]
        used = {p for p in trace.read_text().splitlines()
                if Path(p).relative_to(copy).parts[0] in packages and "__pycache__" not in p}
        derived = set(index.script_code(copy / "workflows/scripts" / f"{script}.py"))
        assert used, trace.name  # the trace works: every step imports the project
        assert used <= derived, (script, sorted(used - derived))
        seen.add(script)
    # the fmi_system study's steps are not in the smoke config (they build three more FMUs
    # and run four masters); their derived inputs are checked by test_derived_inputs_*. A
    # run's metrics are written by its simulate job: scripts/metrics.py serves the system's
    # nor is the Monte Carlo study (test_derived_inputs_* and tests/test_monte_carlo.py),
    # nor the implementation study (tests/test_implementation_workflow.py);
    # scripts/simulate.py runs the system's own master (system_master); the runs' batches
    # run scripts/simulate_batch.py
    system_only = {"system_build", "system_runs", "system_table", "simulate",
                   "monte_carlo_sample", "monte_carlo_batch", "mc_table", "mc_summary",
                   "mc_figures", "implementation"}
    assert seen == {p.stem for p in (copy / "workflows/scripts").glob("*.py")} - system_only


def test_derived_inputs_are_not_everything():
    """The derivation discriminates: what reads recordings does not depend on the FMU glue or
    the plant, and the URDF does not depend on the laws."""
    index = _code_index(REPO)
    code = {p.stem: {str(Path(f).relative_to(REPO)) for f in
                     index.script_code(p)} for p in (REPO / "workflows/scripts").glob("*.py")}
    assert "plant/_native_plant.c" in code["simulate"]
    assert code["simulate_batch"] >= code["simulate"]
    assert "fmus/c/fxsmc_fmi2.c" in code["fmu_build"] and "fmus/c/fxsmc_fp.h" in code["simulate"]
    assert "reports/templates/report.html.j2" in code["report"]
    for rule in ("tables", "report", "paper_figures", "study_figures"):
        assert not {f for f in code[rule] if f.startswith(("fmus/", "plant/_native"))}, rule
    assert not {f for f in code["urdf"] if f.startswith(("fmus/", "reports/", "cosim/loop"))}
    assert "reports/paper_values.py" not in code["simulate_batch"] | code["system_runs"]
    assert {"cosim/system_build.py", "fmus/system/ssp.py",
            "fmus/c/fxsmc_fmi2.c"} <= code["system_build"]
    assert {"cosim/system_run.py", "fmus/system/ssp.py",
            "reports/metrics.py"} <= code["system_runs"]
    assert "reports/system_report.py" in code["system_table"]
    assert {"cosim/monte_carlo.py", "plant/perturbation.py", "fxsmc/monte_carlo_sample_step.py",
            "reports/metrics.py", "plant/_native_plant.c"} <= code["monte_carlo_sample"]
    assert code["monte_carlo_batch"] == code["monte_carlo_sample"]


def _rules_of_every_smk() -> list[tuple[str, str | None, str | None]]:
    """(rule, the script its `script:` runs, the script its `code_of(...)` names)."""
    import re

    out = []
    for smk in sorted((REPO / "workflows/rules").glob("*.smk")):
        for block in re.split(r"\n(?=\s*rule \w+:)", smk.read_text()):
            m = re.match(r"\s*rule (\w+):", block)
            if m:
                script = re.search(r'script:\s*"\.\./scripts/(\w+)\.py"', block)
                code = re.search(r'code_of\("(\w+)"\)', block)
                out.append((m.group(1), script and script.group(1), code and code.group(1)))
    return out


def test_every_rule_with_a_script_has_that_scripts_code_as_input():
    rules = _rules_of_every_smk()
    assert len(rules) >= 9
    for rule, script, code in rules:
        if script is not None:
            assert code == script, (rule, script, code)
    # the runs' batch rules (unnamed in the file, `name:` per batch): their inputs come from
    # batch_inputs (batches.smk), which names the script they run
    simulate = (REPO / "workflows/rules/simulate.smk").read_text()
    batches = (REPO / "workflows/rules/batches.smk").read_text()
    assert simulate.count('"../scripts/simulate_batch.py"') == 1
    assert "**batch_inputs(_keys)" in simulate
    assert 'code_of("simulate_batch")' in batches.split("def batch_inputs")[1].split("\ndef ")[0]


@pytest.mark.parametrize("rel", sorted(TOUCHED))
def test_editing_a_file_reruns_exactly_what_uses_it(smoke_copy, rel):
    copy, _ = smoke_copy
    path = copy / rel
    st, text = path.stat(), path.read_bytes()
    forced = TOUCHED[rel]
    expected = _smk(copy, "-n", "--forcerun", *sorted(forced))
    assert expected.returncode == 0, expected.stderr
    try:
        # an edit: newer than every output and another checksum (Snakemake 9 reruns a job
        # for a newer input only if its content differs from the one recorded)
        path.write_bytes(text + b"\n")
        touched = _smk(copy, "-n")
    finally:
        path.write_bytes(text)
        os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns))
    assert touched.returncode == 0, touched.stderr
    want = planned_jobs(expected.stdout + expected.stderr)
    got = planned_jobs(touched.stdout + touched.stderr)
    assert {rule for rule, _ in want} >= forced | {"report", "all"}
    assert got == want, (sorted(got - want), sorted(want - got))
