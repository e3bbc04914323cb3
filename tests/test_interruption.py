"""Interrupting the workflow (issue 7, item 3; issue 25, item 1): a killed `simulate` job
leaves nothing a later rule takes as complete and is redone alone on the next invocation; a
workflow stopped by SIGINT, SIGTERM or SIGKILL and then resumed ends with the same outputs as
one never stopped; Ctrl-C in a rule with several outputs (Figures 3-8) or in the report, then
the same command, completes, and the interrupted run prints no traceback.

What Snakemake (9.x) does after an interruption, as these tests pin it:

- SIGINT / SIGTERM to the process group: Snakemake stops, removes its lock; running the same
  command again redoes what is missing, nothing else. (Snakemake 9.27's SIGTERM handler
  takes the scheduler's non-reentrant lock: a SIGTERM that lands while the scheduler is
  selecting jobs deadlocks Snakemake, which then never exits; it has to be killed, and
  resuming is the SIGKILL case below. The SIGTERM test allows for that.)
- SIGKILL: Snakemake cannot remove its lock, so the same command again fails with a
  LockException naming ``--unlock``; after ``snakemake --unlock`` it redoes what is missing.
- An output on disk whose job Snakemake had not yet registered as finished (the job was
  killed between the atomic rename and its exit, or between two outputs of a rule with
  several) is marked incomplete; bare Snakemake then asks for ``--rerun-incomplete``
  (IncompleteFilesException). The workflow's default profile (profiles/default) sets it,
  so the same command again redoes that job. A job killed before the rename leaves no
  output, so Snakemake just sees a missing file.
- Ctrl-C: each job stopped in its step says so in one line (fxsmc.interrupt), no traceback.

The workflow is stopped at a chosen point by freezing the whole process group (SIGSTOP),
checking the state on disk and in Snakemake's output, and only then sending the signal, so
the moment of the kill is not left to timing.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd
import pytest
import yaml
from mcap.reader import make_reader

from cosim.recording import RUN_RECORD, RecordingError, read_metadata, read_run
from tests.workflow_plan import jobs as announced_jobs

# Every test here interrupts and resumes real workflows (~8 min in all): out of the default
# suite, run by .ci/run.
pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[1]
SNAKEMAKE = [sys.executable, "-m", "snakemake"]
# Four short runs (2 laws x 2 scales), so that a kill can find runs finished, one running
# and some not started yet.
CONFIG = yaml.safe_load((REPO / "workflows/smoke.yaml").read_text())
# Long enough that a job spends a few hundred ms writing its recording (the kill point of
# the "while-recording" case) even with the fast plant and recorder.
CONFIG["defaults"]["duration_s"] = 8.0
CONFIG["studies"]["paper_case"]["laws"] = ["FxNTSMC", "NFTSMC2"]
CONFIG["studies"]["paper_case"]["scales"] = [0.1, 0.2]
CONFIG["results"] = "results"  # the paths below (the smoke config's own is results/smoke)
# One run per simulate job (the batch rules of workflows/rules/simulate.smk with batches of
# one), so that a kill finds runs finished, one running and some not started yet; a batch
# of several runs is one job like this one (tests/test_batches.py: what it writes).
CONFIG["batch_runs"] = 1
RUNS = [f"results/runs/{law}/paper/paper/s{s}/run.mcap"
        for law in ("FxNTSMC", "NFTSMC2") for s in ("0.1", "0.2")]
MCAP_TMP_RE = re.compile(r"\.run\.mcap\.tmp-\w+")  # cosim.recording's temporary file
TMP_RE = re.compile(rf"{MCAP_TMP_RE.pattern}|\.metrics\.json\.\w+\.tmp")  # + filerules
POLL_S = 0.01
TIMEOUT_S = 120.0


# --------------------------------------------------------------------------- helpers


def _config(tmp_path: Path) -> Path:
    path = tmp_path / "interrupt.yaml"
    path.write_text(yaml.safe_dump(CONFIG))
    return path


def _cmd(cwd: Path, config: Path, *args: str) -> list[str]:
    return [*SNAKEMAKE, "--snakefile", str(REPO / "Snakefile"), "--directory", str(cwd),
            *args, "--configfile", str(config)]


def _env() -> dict[str, str]:
    return dict(os.environ, PYTHONPATH=str(REPO))


def _signal_group(pgid: int, sig: int) -> None:
    try:
        os.killpg(pgid, sig)
    except (ProcessLookupError, PermissionError):  # every process already gone
        pass


def _kill_group(pgid: int) -> None:
    _signal_group(pgid, signal.SIGKILL)
    _signal_group(pgid, signal.SIGCONT)


def _smk(*args: str, cwd: Path, config: Path) -> subprocess.CompletedProcess:
    """One Snakemake invocation to its end, in its own session: never left running."""
    proc = subprocess.Popen(_cmd(cwd, config, *args), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, cwd=cwd, env=_env(),
                            start_new_session=True)
    try:
        out, _ = proc.communicate(timeout=TIMEOUT_S)
    finally:
        _kill_group(proc.pid)
        proc.wait()
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, "")


def _session(sid: int) -> list[tuple[int, str, str]]:
    """(pid, state, cmdline) of every process in session `sid`, zombies included."""
    procs = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(
                errors="replace")
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2:].split()  # after "pid (comm) "
        if int(fields[3]) == sid:  # state ppid pgrp session ...
            procs.append((int(entry.name), fields[0], cmdline))
    return procs


def _alive(sid: int) -> list[tuple[int, str, str]]:
    return [p for p in _session(sid) if p[1] not in ("Z", "X")]


def _wait(what: str, predicate, timeout: float = TIMEOUT_S):
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")
        time.sleep(POLL_S)


@dataclass
class Jobs:
    """Jobs as Snakemake's output announces them: jobid -> (rule, outputs), and finished."""

    rules: dict[int, tuple[str, list[str]]] = field(default_factory=dict)
    finished: set[int] = field(default_factory=set)

    def outputs(self, rule: str, *, finished: bool | None = None) -> set[str]:
        """The outputs of the jobs of `rule`; "simulate": of every run's batch rule."""
        return {o for j, (r, outs) in self.rules.items()
                if (r.startswith("simulate_") if rule == "simulate" else r == rule)
                and (finished is None or (j in self.finished) == finished) for o in outs}

    def runs(self, *, finished: bool | None = None) -> set[str]:
        """The recordings among the simulate jobs' outputs (each job also writes the run's
        metrics.json beside its run.mcap)."""
        return {o for o in self.outputs("simulate", finished=finished)
                if o.endswith("/run.mcap")}

    def running_outputs(self) -> set[str]:
        return {o for j, (_, outs) in self.rules.items() if j not in self.finished for o in outs}


_FINISHED_RE = re.compile(r"Finished jobid: (\d+) \(Rule: (\w+)\)")


def _jobs(text: str) -> Jobs:
    """The job blocks (``rule simulate:`` / ``    output: ...`` / ``    jobid: 4``, parsed
    by tests/workflow_plan.py) and the ``Finished jobid: 4 (Rule: simulate)`` lines.
    Snakemake prints "Finished" only after it has recorded the job's metadata, so a
    finished job here is a registered one."""
    jobs = Jobs()
    for job in announced_jobs(text):
        if job.jobid is not None:
            jobs.rules[job.jobid] = (job.rule, list(job.outputs))
    for line in text.splitlines():
        if m := _FINISHED_RE.fullmatch(line.strip()):
            jobs.finished.add(int(m.group(1)))
    return jobs


def _job_stats(text: str) -> dict[str, int]:
    """The 'Job stats' table: rule -> count."""
    stats, on = {}, False
    for line in text.splitlines():
        parts = line.split()
        if parts[:2] == ["job", "count"]:
            on = True
        elif on and parts and not parts[0].startswith("-"):
            if parts[0] == "total":
                break
            stats[parts[0]] = int(parts[1])
    return stats


def _incomplete_files(text: str) -> set[str]:
    assert "IncompleteFilesException" in text, text[-3000:]
    listed = text[text.index("Incomplete files:") + len("Incomplete files:"):]
    return {line.strip() for line in listed.splitlines() if line.strip().startswith("results/")}


def _log_of(run: str) -> str:
    """results/runs/<law>/<params>/<ic>/s<scale>/run.mcap -> its simulate log."""
    key = Path(run).parent.relative_to("results/runs")
    return f"results/logs/simulate/{key}.log"


def _fingerprint(path: Path) -> tuple[int, int, str]:
    st = path.stat()
    return st.st_ino, st.st_mtime_ns, hashlib.sha256(path.read_bytes()).hexdigest()


class Workflow:
    """`snakemake --cores N` running in the background, in its own session (sid = pid)."""

    def __init__(self, cwd: Path, config: Path, cores: int):
        self.cwd = cwd
        self.log = cwd / "snakemake.out"
        with open(self.log, "w") as fh:
            self.proc = subprocess.Popen(_cmd(cwd, config, "--cores", str(cores)), stdout=fh,
                                         stderr=subprocess.STDOUT, cwd=cwd, env=_env(),
                                         start_new_session=True)
        self.sid = self.proc.pid

    def jobs(self) -> Jobs:
        return _jobs(self.log.read_text())

    def in_flight(self, jobs: Jobs, recording: bool) -> set[str]:
        """Running simulate jobs, without their recording yet, that have begun (log written)
        or, with `recording`, are writing their recording (temporary file present)."""
        out = set()
        for o in jobs.runs(finished=False):
            run = self.cwd / o
            if run.exists() or not run.parent.is_dir():
                continue
            if recording:
                if any(MCAP_TMP_RE.fullmatch(p.name) for p in run.parent.iterdir()):
                    out.add(o)
            elif (self.cwd / _log_of(o)).exists():
                out.add(o)
        return out

    def _stopped(self) -> bool:
        # again and again: a process forked while the signal went out is not stopped yet
        os.killpg(self.sid, signal.SIGSTOP)
        return all(state in "TtZX" for _, state, _ in _session(self.sid))

    def freeze_midway(self, recording: bool) -> tuple[Jobs, set[str]]:
        """Wait until >= 1 simulate job is finished and >= 1 is `in_flight`, with no output
        of a running job on disk yet; return with the whole group stopped (SIGSTOP), and
        the simulate jobs caught in flight."""

        def candidate():
            if self.proc.poll() is not None:
                raise AssertionError("the workflow ended before the kill point:\n"
                                     + self.log.read_text()[-3000:])
            jobs = self.jobs()
            return jobs.runs(finished=True) and self.in_flight(jobs, recording)

        deadline = time.monotonic() + TIMEOUT_S
        while True:
            _wait("a simulate job midway", candidate,
                  timeout=max(1.0, deadline - time.monotonic()))
            _wait("the group to stop", self._stopped, 30)
            jobs = self.jobs()
            in_flight = self.in_flight(jobs, recording)
            on_disk = {o for o in jobs.running_outputs() if (self.cwd / o).exists()}
            simulating = [p for p in _alive(self.sid) if ".simulate_batch.py" in p[2]]
            if in_flight and simulating and not on_disk and jobs.runs(finished=True):
                return jobs, in_flight
            os.killpg(self.sid, signal.SIGCONT)  # a job between rename and exit: go on
            time.sleep(0.05)
            if time.monotonic() > deadline:
                raise AssertionError("no clean kill point found")

    def stop(self, sig: int, grace_s: float | None = None) -> bool:
        """Send `sig` to the (stopped) group, let it act, wait for every process to end.

        With `grace_s`, a Snakemake still running that long after the signal, with all its
        jobs gone, is SIGKILLed, as a batch system does after its grace period; returns
        whether Snakemake ended before the grace period ran out."""
        os.killpg(self.sid, sig)
        _signal_group(self.sid, signal.SIGCONT)
        exited = True
        try:
            self.proc.wait(timeout=TIMEOUT_S if grace_s is None else grace_s)
        except subprocess.TimeoutExpired:
            if grace_s is None:
                raise
            exited = False
            stuck = _alive(self.sid)
            assert [pid for pid, _, _ in stuck] == [self.sid], stuck  # Snakemake alone
            os.killpg(self.sid, signal.SIGKILL)
            self.proc.wait(timeout=30)
        _wait("every process of the workflow to end", lambda: not _alive(self.sid), 30)
        return exited

    def close(self) -> None:
        _kill_group(self.sid)
        if self.proc.poll() is None:
            self.proc.wait(timeout=30)


def _resume(cwd: Path, config: Path) -> tuple[subprocess.CompletedProcess, list[str]]:
    """README "Interrupted?": run the same command again; unlock when Snakemake asks (and
    add --rerun-incomplete if it asks, which the default profile should make it never do).
    Returns the final run and what Snakemake asked for, in order."""
    asked: list[str] = []
    extra: list[str] = []
    for _ in range(4):
        r = _smk("--cores", "2", *extra, cwd=cwd, config=config)
        out = r.stdout
        if r.returncode == 0:
            return r, asked
        if "LockException" in out and "--unlock" in out and "unlock" not in asked:
            asked.append("unlock")
            u = _smk("--unlock", cwd=cwd, config=config)
            assert u.returncode == 0 and "Unlocked working directory" in u.stdout, u.stdout
        elif "IncompleteFilesException" in out and "--rerun-incomplete" in out and not extra:
            asked.append("rerun-incomplete")
            extra = ["--rerun-incomplete"]
        else:
            break
    raise AssertionError(f"resuming failed after {asked}:\n{out[-4000:]}")


def _check_nothing_looks_complete(cwd: Path, killed: set[str]) -> None:
    """No output of an unfinished job; every file in a run directory is a complete output
    (a valid recording, its metrics) or a hidden temporary file no rule reads."""
    for o in killed:
        assert not (cwd / o).exists(), o
        assert not (cwd / o).with_name("metrics.json").exists(), o
    res = cwd / "results"
    for path in sorted((res / "runs").rglob("*")):
        if path.is_dir():
            continue
        if path.name == "run.mcap":
            read_run(path)  # complete: footer, summary and every CRC check out
        elif path.name == "metrics.json":
            assert (path.parent / "run.mcap").is_file()
            json.loads(path.read_text())
        else:
            assert TMP_RE.fullmatch(path.name), path  # hidden, not named like an output
            if MCAP_TMP_RE.fullmatch(path.name):
                with pytest.raises(RecordingError):
                    read_run(path)
    # not all runs are done, so nothing downstream of them may exist
    assert not (res / "tables/table4.csv").exists()
    assert not (res / "report/report.html").exists()


def _raw_messages(path: Path) -> list[tuple[str, int, int, int, bytes]]:
    with open(path, "rb") as fh:
        return [(ch.topic, m.log_time, m.publish_time, m.sequence, m.data)
                for _, ch, m in make_reader(fh).iter_messages(log_time_order=False)]


def _assert_same_outputs(a: Path, b: Path) -> None:
    for run in RUNS:
        ra, rb = a / run, b / run
        assert _raw_messages(ra) == _raw_messages(rb), run
        fa, fb = read_run(ra), read_run(rb)
        assert list(fa) == list(fb), run
        for topic in fa:
            pd.testing.assert_frame_equal(fa[topic], fb[topic], check_exact=True, obj=topic)
            assert fa[topic].attrs == fb[topic].attrs
        ma, mb = read_metadata(ra)[RUN_RECORD], read_metadata(rb)[RUN_RECORD]
        ma.pop("git_commit")  # others may commit between the two runs
        mb.pop("git_commit")
        assert ma == mb, run
        metrics = Path(run).with_name("metrics.json")
        assert (a / metrics).read_bytes() == (b / metrics).read_bytes(), metrics
    for table in ("results/tables/table4.csv", "results/tables/table4.md"):
        assert (a / table).read_bytes() == (b / table).read_bytes(), table
    for d in (a, b):  # the report embeds provenance (time, commit): present, not compared
        html = (d / "results/report/report.html").read_text()
        assert "</html>" in html and "Table 4" in html


# --------------------------------------------------------------------------- 1. one job


@pytest.mark.parametrize("when", ["while-recording", "after-rename"])
def test_killed_simulate_job_is_redone_alone(tmp_path, when):
    """SIGKILL to the whole workflow (one core, so one job at a time) while a simulate job
    writes its recording ("while-recording"), or after its recording is complete on disk but
    before Snakemake has registered the job ("after-rename": Snakemake stopped first)."""
    config = _config(tmp_path)
    wf = Workflow(tmp_path, config, cores=1)
    try:
        jobs, recording = wf.freeze_midway(recording=True)
        (killed,) = recording
        done = jobs.runs(finished=True)
        if when == "after-rename":
            for pid, _, _ in _alive(wf.sid):  # resume the job; Snakemake stays stopped
                if pid != wf.sid:
                    os.kill(pid, signal.SIGCONT)
            _wait("the job to finish its recording and exit",
                  lambda: (tmp_path / killed).exists() and not any(
                      ".simulate_batch.py" in cmd for _, _, cmd in _alive(wf.sid)), 60)
        wf.stop(signal.SIGKILL)
    finally:
        wf.close()
    assert len(done) >= 1 and killed not in done
    missing = {r for r in RUNS if not (tmp_path / r).exists()}
    kept = {r: _fingerprint(tmp_path / r) for r in RUNS if (tmp_path / r).exists()}
    assert set(kept) == done | ({killed} if when == "after-rename" else set())
    assert (killed in missing) == (when == "while-recording")
    # after-rename: complete on disk, just not registered (checked valid here)
    _check_nothing_looks_complete(tmp_path, missing)

    # The same command again. Snakemake checks for incomplete files (while building the DAG)
    # before it takes the lock, which the SIGKILL left behind. It cannot tell a complete file
    # from half a one, and the workflow's default profile (profiles/default) reruns a job
    # whose outputs are marked: after-rename, the killed job is redone without being asked.
    extra: list[str] = []
    redo = missing | ({killed} if when == "after-rename" else set())
    r = _smk("--cores", "2", cwd=tmp_path, config=config)
    assert r.returncode != 0
    assert "IncompleteFilesException" not in r.stdout, r.stdout[-3000:]
    if when == "after-rename":
        # without the default profile Snakemake asks for --rerun-incomplete, naming both
        # outputs of the job: the recording and the metrics written after it
        bare = _smk("-n", "--workflow-profile", "none", cwd=tmp_path, config=config)
        assert _incomplete_files(bare.stdout) == {killed,
                                                  str(Path(killed).with_name("metrics.json"))}
    assert {x for x in RUNS if not (tmp_path / x).exists()} == missing  # nothing ran
    u = _smk("--unlock", cwd=tmp_path, config=config)
    assert u.returncode == 0 and "Unlocked working directory" in u.stdout, u.stdout[-3000:]

    dry = _smk("-n", *extra, cwd=tmp_path, config=config)
    assert dry.returncode == 0, dry.stdout[-3000:]
    assert "IncompleteFilesException" not in dry.stdout
    planned = _jobs(dry.stdout)
    stats = _job_stats(dry.stdout)
    assert planned.runs() == redo
    assert sum(n for rule, n in stats.items() if rule.startswith("simulate_")) == len(redo)
    no_metrics = {str(Path(x).with_name("metrics.json")) for x in RUNS
                  if not (tmp_path / x).with_name("metrics.json").exists()}
    # the metrics are the simulate job's second output: those of the redone runs only
    planned_metrics = planned.outputs("simulate") - planned.runs()
    assert planned_metrics == {str(Path(x).with_name("metrics.json")) for x in redo}
    assert no_metrics <= planned_metrics
    # every planned job is one whose outputs are missing (or the forced one): nothing that
    # had finished before the kill runs again
    before = {o for j, (_, outs) in jobs.rules.items() if j in jobs.finished for o in outs}
    forced = {killed, str(Path(killed).with_name("metrics.json"))}  # the job's two outputs
    for rule, outs in planned.rules.values():
        assert not before & set(outs), (rule, outs)
        assert all(not (tmp_path / o).exists() or o in forced for o in outs), (rule, outs)

    r = _smk("--cores", "2", *extra, cwd=tmp_path, config=config)
    assert r.returncode == 0, r.stdout[-3000:]
    ran = _jobs(r.stdout)
    assert ran.runs() == ran.runs(finished=True) == redo
    for run, fp in kept.items():
        if run not in redo:  # the runs that had finished are not redone
            assert _fingerprint(tmp_path / run) == fp, run
    for run in RUNS:
        read_run(tmp_path / run)
    again = _smk("-n", cwd=tmp_path, config=config)
    assert again.returncode == 0 and "Nothing to be done" in again.stdout, again.stdout[-2000:]


# --------------------------------------------------------------------------- 2. workflow


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("uninterrupted")
    r = _smk("--cores", "2", cwd=d, config=_config(d))
    assert r.returncode == 0, r.stdout[-3000:]
    return d


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGKILL],
                         ids=lambda s: signal.Signals(s).name)
def test_interrupted_then_resumed_equals_uninterrupted(tmp_path, uninterrupted, sig):
    config = _config(tmp_path)
    wf = Workflow(tmp_path, config, cores=2)
    try:
        _, in_flight = wf.freeze_midway(recording=False)
        # SIGTERM: Snakemake 9's handler takes the scheduler's (non-reentrant) lock; if the
        # signal lands while the main thread holds it (selecting jobs), Snakemake hangs for
        # ever. Then it is killed after a grace period, and resuming is the SIGKILL case.
        exited = wf.stop(sig, grace_s=15.0 if sig == signal.SIGTERM else None)
    finally:
        wf.close()
    assert wf.proc.returncode != 0
    missing = {r for r in RUNS if not (tmp_path / r).exists()}
    assert in_flight <= missing
    _check_nothing_looks_complete(tmp_path, missing)
    if sig == signal.SIGINT:  # KeyboardInterrupt in the job: the recorder cleans up
        assert not [p for p in (tmp_path / "results/runs").rglob("*") if TMP_RE.fullmatch(
            p.name)]

    r, asked = _resume(tmp_path, config)
    # SIGINT/SIGTERM: Snakemake shuts down and unlocks; SIGKILL: it must be unlocked first.
    # Never --rerun-incomplete: no output of a running job was on disk at the kill.
    shut_down = exited and sig != signal.SIGKILL
    assert asked == ([] if shut_down else ["unlock"]), (asked, r.stdout[-3000:])
    ran = _jobs(r.stdout)
    assert ran.runs() == missing  # the finished runs are not redone
    again = _smk("-n", cwd=tmp_path, config=config)
    assert again.returncode == 0 and "Nothing to be done" in again.stdout, again.stdout[-2000:]
    _assert_same_outputs(uninterrupted, tmp_path)


# ------------------------------------------------- 3. Ctrl-C in a rule with several outputs


SMOKE = yaml.safe_load((REPO / "workflows/smoke.yaml").read_text())
SMOKE["results"] = "results"
FIGURES = [f"results/figures/fig{i}.{ext}" for i in range(3, 9) for ext in ("png", "svg")]
REPORT = "results/report/report.html"
INTERRUPTED_RE = re.compile(r"fxsmc: rule (\w+) interrupted; run the same command again")


def _in_step(sid: int, script: str) -> list[int]:
    """Pids of the job running workflows/scripts/<script> that are inside the step: numpy,
    which only the step's own imports load (after fxsmc.interrupt is in place), is mapped."""
    out = []
    for pid, state, cmd in _alive(sid):
        if f".{script}" in cmd and state not in "ZX":
            try:
                maps = Path(f"/proc/{pid}/maps").read_text()
            except OSError:
                continue
            if "_multiarray_umath" in maps:
                out.append(pid)
    return out


def _ctrl_c(wf: Workflow, script: str, ready) -> str:
    """Wait until the job of `script` is inside its step and `ready()`, freeze the group,
    check that it still is, send SIGINT to the whole group (as a terminal's Ctrl-C does)
    and wait for every process to end; the workflow's output."""
    deadline = time.monotonic() + 4 * TIMEOUT_S
    while True:
        if wf.proc.poll() is not None:
            raise AssertionError("the workflow ended before the interrupt:\n"
                                 + wf.log.read_text()[-3000:])
        if _in_step(wf.sid, script) and ready():
            _wait("the group to stop", wf._stopped, 30)
            if _in_step(wf.sid, script) and ready():
                break
            os.killpg(wf.sid, signal.SIGCONT)
        if time.monotonic() > deadline:
            raise AssertionError(f"{script} never reached its step")
        time.sleep(POLL_S)
    wf.stop(signal.SIGINT)
    return wf.log.read_text()


def test_ctrl_c_in_the_figures_and_the_report_then_the_same_command(tmp_path):
    """Ctrl-C while Figures 3-8 are being written (some on disk, the rest not), then the same
    command; Ctrl-C in the report, then the same command: each ends like a run never
    stopped, and each interrupted job says so in one line, with no traceback. One core, so
    that the interrupted job is the only one running."""
    config = tmp_path / "smoke.yaml"
    config.write_text(yaml.safe_dump(SMOKE))
    wf = Workflow(tmp_path, config, cores=1)
    try:
        out = _ctrl_c(wf, "paper_figures.py", lambda: (tmp_path / FIGURES[0]).exists())
    finally:
        wf.close()
    on_disk = [f for f in FIGURES if (tmp_path / f).exists()]
    assert on_disk and len(on_disk) < len(FIGURES), on_disk  # stopped between two outputs
    assert "Traceback" not in out and "KeyboardInterrupt" not in out, out[-4000:]
    assert INTERRUPTED_RE.findall(out) == ["paper_figures"], out[-3000:]
    # bare Snakemake takes the figures on disk for half-written ones and stops
    bare = _smk("-n", "--workflow-profile", "none", cwd=tmp_path, config=config)
    assert bare.returncode != 0 and _incomplete_files(bare.stdout) >= set(on_disk)

    wf = Workflow(tmp_path, config, cores=1)  # the same command again
    try:
        out = _ctrl_c(wf, "report.py", lambda: all((tmp_path / f).exists() for f in FIGURES))
    finally:
        wf.close()
    ran = _jobs(out)
    assert {o for o in ran.outputs("paper_figures", finished=True)} == set(FIGURES)
    assert not (tmp_path / REPORT).exists()
    assert "Traceback" not in out and "KeyboardInterrupt" not in out, out[-4000:]
    assert INTERRUPTED_RE.findall(out) == ["report"], out[-3000:]

    r = _smk("--cores", "2", cwd=tmp_path, config=config)  # and again
    assert r.returncode == 0, r.stdout[-3000:]
    assert _job_stats(r.stdout).get("report") == 1 and "paper_figures" not in _job_stats(r.stdout)
    html = (tmp_path / REPORT).read_text()
    assert "</html>" in html and "Table 4" in html
    again = _smk("-n", cwd=tmp_path, config=config)
    assert again.returncode == 0 and "Nothing to be done" in again.stdout, again.stdout[-2000:]
