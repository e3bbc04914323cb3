"""tests/workflow_plan.py: its parser reads the plan Snakemake itself summarises, a cached dry
run (Snakemake forked from the test's process) gives the plan a fresh `python -m snakemake
-n` gives, and the cache key follows every file of the workflow (an edited rule is never
read from a stale entry)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests import workflow_plan as wp

REPO = wp.REPO
SMOKE = ["--snakefile", str(REPO / "Snakefile"), "--directory", "DIR", "-n",
         "--configfile", str(REPO / "workflows/smoke.yaml")]


def _args(cwd: Path, *extra: str) -> list[str]:
    return [str(cwd) if a == "DIR" else a for a in SMOKE] + list(extra)


@pytest.fixture(scope="module")
def fresh(tmp_path_factory):
    """The smoke config's dry run by `python -m snakemake` in a new interpreter (no cache, no
    fork), and its directory."""
    cwd = tmp_path_factory.mktemp("fresh")
    r = subprocess.run([sys.executable, "-m", "snakemake", *_args(cwd)], capture_output=True,
                       text=True, cwd=cwd, env=dict(os.environ, PYTHONPATH=str(REPO)))
    assert r.returncode == 0, r.stderr
    return cwd, r


def test_the_parser_reads_the_jobs_snakemake_summarises(tmp_path, fresh):
    """Every (rule, output) the parser finds in the dry run is a line of Snakemake's own
    `--summary` of the same plan (output file, rule), and nothing else is."""
    _, r = fresh
    plan = wp.planned_outputs(r.stdout)
    summary = wp._run([a for a in _args(tmp_path) if a != "-n"] + ["--summary"], tmp_path,
                      dict(os.environ, PYTHONPATH=str(REPO)))
    assert summary.returncode == 0, summary.stderr
    rows = [ln.split("\t") for ln in summary.stdout.splitlines()]
    assert rows[0][:3] == ["output_file", "date", "rule"]
    want = {(row[2], row[0]) for row in rows[1:]}
    got = {(rule, o) for rule, outs in plan.items() for o in outs}
    assert got == want, (sorted(got - want), sorted(want - got))
    assert plan["all"] == [] and {"report", "tables", "urdf"} <= set(plan)
    found = wp.jobs(r.stdout)
    assert len({j.jobid for j in found}) == len(found) and None not in {j.jobid for j in found}
    assert sorted(wp.planned_recordings(r.stdout)) == sorted(
        o for _, o in want if o.endswith("/run.mcap"))


def test_a_cached_dry_run_is_the_fresh_one(tmp_path, fresh, monkeypatch):
    fresh_dir, r = fresh
    monkeypatch.setenv(wp.CACHE_ENV, str(tmp_path / "cache"))
    first, second = tmp_path / "a", tmp_path / "b"
    first.mkdir(), second.mkdir()
    a = wp.snakemake(_args(first), first)  # a miss: Snakemake runs
    entries = sorted((tmp_path / "cache").glob("*.pickle"))
    assert len(entries) == 1
    stamp = entries[0].stat().st_mtime_ns
    b = wp.snakemake(_args(second), second)  # a hit: read back, with its own directory
    assert sorted((tmp_path / "cache").glob("*.pickle")) == entries
    assert entries[0].stat().st_mtime_ns == stamp
    assert not (second / ".snakemake").exists()  # no Snakemake ran there
    for got, cwd in ((a, first), (b, second)):
        assert got.returncode == r.returncode == 0
        # the same jobs (Snakemake's order of independent jobs varies from run to run)
        assert set(wp.jobs(got.stdout)) == set(wp.jobs(r.stdout))
        assert len(wp.jobs(got.stdout)) == len(wp.jobs(r.stdout))
        assert f"Working directory: {cwd}" in got.stdout
        assert str(fresh_dir) not in got.stdout + got.stderr
    # a run that is not a dry run, or in a directory with Snakemake's state, is not cached
    assert wp.dry_run_key(_args(first), first, dict(os.environ)) is None  # a has .snakemake
    assert wp.dry_run_key([a for a in _args(second) if a != "-n"], second,
                          dict(os.environ)) is None


def test_the_key_holds_the_command_the_environment_and_the_directory(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(REPO))
    key = wp.dry_run_key(_args(tmp_path), tmp_path, env)
    assert key == wp.dry_run_key(_args(tmp_path), tmp_path, dict(env))
    assert key != wp.dry_run_key(_args(tmp_path, "--forceall"), tmp_path, env)
    assert key != wp.dry_run_key(_args(tmp_path), tmp_path, dict(env, PYTHONPATH="/x"))
    assert key != wp.dry_run_key(_args(tmp_path), tmp_path, dict(env, FXSMC_FMU_CACHE="/x"))
    (tmp_path / "extra.yaml").write_text("results: results/x\n")
    with_file = wp.dry_run_key(_args(tmp_path), tmp_path, env)
    assert with_file != key
    (tmp_path / "extra.yaml").write_text("results: results/y\n")
    assert wp.dry_run_key(_args(tmp_path), tmp_path, env) not in (key, with_file)
    # the content of a config named on the command line, wherever it lies
    other = tmp_path / "elsewhere"
    other.mkdir()
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text("a: 1\n")
    named = wp.dry_run_key(["-n", "--configfile", str(cfg)], other, env)
    cfg.write_text("a: 2\n")
    assert wp.dry_run_key(["-n", "--configfile", str(cfg)], other, env) != named
    # a directory outside the checkout named on the command line (a profile): not keyed
    assert wp.dry_run_key(["-n", "--profile", str(tmp_path)], other, env) is None
    for i in range(wp.MAX_DIR_FILES + 1):
        (other / f"f{i}").write_text(str(i))
    assert wp.dry_run_key(["-n"], other, env) is None


def test_the_key_follows_every_file_of_the_workflow(tmp_path):
    """A copy of the workflow's files keys as the checkout; an edited rule, an edited module
    the Snakefile imports, a new rule file each give another key; undoing the edit gives the
    first key back."""
    copy = tmp_path / "copy"
    for path in wp._files(REPO):
        dest = copy / path.relative_to(REPO)
        dest.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(path, dest)
    key = wp.workflow_key(copy)
    assert key == wp.workflow_key(REPO)
    seen = {key}
    for rel in ("workflows/rules/simulate.smk", "Snakefile", "cosim/sweep.py",
                "workflows/config.schema.yaml", "profiles/default/config.yaml"):
        path = copy / rel
        text = path.read_bytes()
        path.write_bytes(text + b"\n# an edit\n")
        edited = wp.workflow_key(copy)
        assert edited not in seen, rel
        seen.add(edited)
        path.write_bytes(text)
        assert wp.workflow_key(copy) == key, rel
    (copy / "workflows/rules/new.smk").write_text("rule new:\n    output: 'x'\n")
    assert wp.workflow_key(copy) not in seen


@pytest.mark.parametrize("shadow", [False, True])
def test_a_forked_snakemake_imports_what_a_new_interpreter_would(tmp_path, shadow):
    """Forked from the test's process (which imported the checkout's packages), Snakemake's
    Snakefile imports the project from PYTHONPATH as `python -m snakemake` does: the
    checkout's `filerules`, or a copy's when the copy is on PYTHONPATH; a sitecustomize on
    the path means a new interpreter."""
    import filerules

    site = tmp_path / "site"
    (site / "filerules").mkdir(parents=True)
    (site / "filerules/__init__.py").write_text("WHO = 'the copy'\n")
    (tmp_path / "Snakefile").write_text(
        "import filerules\nprint('IMPORTED', filerules.__file__, getattr(filerules, 'WHO', "
        "'the checkout'))\nrule all:\n    output: 'x'\n    shell: 'touch {output}'\n")
    env = dict(os.environ, PYTHONPATH=str(site) if shadow else str(REPO))
    args = ["--snakefile", str(tmp_path / "Snakefile"), "--directory", str(tmp_path), "-n"]
    assert wp._can_fork(env)
    forked = wp._run(args, tmp_path, env)
    new = subprocess.run([sys.executable, "-m", "snakemake", *args], capture_output=True,
                         text=True, cwd=tmp_path, env=env)
    line = [ln for ln in forked.stdout.splitlines() if ln.startswith("IMPORTED")]
    assert line == [ln for ln in new.stdout.splitlines() if ln.startswith("IMPORTED")]
    who = "the copy" if shadow else "the checkout"
    where = site / "filerules/__init__.py" if shadow else Path(filerules.__file__)
    assert line == [f"IMPORTED {where} {who}"]
    assert forked.returncode == new.returncode == 0
    assert filerules.__file__ == str(REPO / "filerules/__init__.py")  # this process: unchanged
    (site / "sitecustomize.py").write_text("")
    assert not wp._can_fork(dict(env, PYTHONPATH=str(site)))
