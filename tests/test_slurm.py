"""The SLURM profile on a real (single-node) Slurm cluster brought up on this machine.

The cluster is Debian's ``munged``, ``slurmctld`` and ``slurmd`` (installed by ``.ci/setup``),
configured here in a temporary directory: no accounting database (job status through
``squeue``), ``proctrack/linuxproc`` + ``task/none`` (no cgroups), a private munge key and
socket. Every daemon runs in the foreground as a child of this process and is stopped by its
own process id. The workflow runs through ``workflows/profiles/slurm`` unchanged; the settings
that only this test cluster needs are passed on the command line (`CLUSTER_ARGS`).

The results must equal a local run of the same configuration bit for bit (`assert_same_results`),
except each recording's ``fxsmc.host`` metadata record: it holds the wall-clock time, host name
and platform of the process that wrote it (see `cosim.recording.provenance`), which differ between
any two runs by design. Everything else in a recording (schemas, channels with their metadata,
every message's channel, times, sequence and payload bytes, the ``fxsmc.run`` record) is compared.

Only one such cluster runs on the machine at a time (a lock file), because Slurm's inner
``srun`` reads ``/etc/slurm/slurm.conf`` (the jobstep plugin drops ``SLURM_CONF`` from its
environment): the test writes its configuration there and restores what was there before.
"""

from __future__ import annotations

import fcntl
import json
import os
import pwd
import re
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator, Sequence
from pathlib import Path

import pytest
from mcap.reader import make_reader

REPO = Path(__file__).resolve().parents[1]
PROFILE = REPO / "workflows/profiles/slurm"
SBIN = os.pathsep.join([os.environ.get("PATH", ""), "/usr/sbin", "/sbin"])
DAEMONS = ("munged", "slurmctld", "slurmd")
CLIENTS = ("sbatch", "squeue", "scontrol", "sinfo", "srun", "scancel")
SYSTEM_CONF = Path("/etc/slurm/slurm.conf")
MARKER = "# written by fxsmc tests/test_slurm.py"
LOCK = Path(tempfile.gettempdir()) / "fxsmc-slurm-test.lock"
# The plugin's first status check waits this long; with squeue as the status command it needs
# MinJobAge >= 3 x this, or it falls back to sacct, which hangs without an accounting database.
INIT_STATUS_S = 2
MIN_JOB_AGE_S = 3600  # completed jobs stay in squeue for the whole test run
# What only this test cluster needs (a real cluster has accounts, and usually sacct):
CLUSTER_ARGS = ("--slurm-no-account", "--slurm-status-command", "squeue",
                "--slurm-init-seconds-before-status-checks", str(INIT_STATUS_S))
WORKFLOW_TIMEOUT_S = 1200


def _which(name: str) -> str | None:
    return shutil.which(name, path=SBIN)


def why_no_slurm() -> str | None:
    """The reason this machine cannot host the test cluster, or None."""
    missing = [c for c in DAEMONS + CLIENTS if not _which(c)]
    if missing:
        return (f"Slurm/munge not installed ({', '.join(missing)} missing); .ci/setup installs "
                "them with apt-get when run as root")
    if os.geteuid() != 0:
        return "needs root: slurmd runs jobs as root and the test writes /etc/slurm/slurm.conf"
    try:
        pwd.getpwnam("munge")
    except KeyError:
        return "no 'munge' user (munged refuses to run as root)"
    return None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait(what: str, ready, procs: Sequence[subprocess.Popen], timeout: float = 60.0) -> None:
    """Poll ready() until true; fail early, naming the daemon, if one of procs has exited."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for p in procs:
            if p.poll() is not None:
                raise RuntimeError(f"{what}: {p.args[0]} exited with {p.returncode}")
        if ready():
            return
        time.sleep(0.2)
    raise RuntimeError(f"{what}: not ready after {timeout:.0f} s")


class Cluster:
    """One node (this machine), one partition, the daemons as children of this process.

    root: a private directory (world-traversable, so that munged, running as the munge user,
    can reach its own subdirectory) holding the configuration, state, spool and logs.
    """

    def __init__(self, root: Path, system_conf: Path = SYSTEM_CONF):
        self.root = root
        self.system_conf = system_conf
        self.conf = root / "slurm.conf"
        self.env = dict(os.environ, SLURM_CONF=str(self.conf), PATH=SBIN)
        self.procs: list[subprocess.Popen] = []
        self._backup: bytes | None = None
        self._backup_mode = 0o644
        self._made_etc = False

    # ------------------------------------------------------------------ configuration
    def _node_line(self) -> str:
        """This machine as slurmd sees it (`slurmd -C`: CPUs, sockets, cores, memory)."""
        out = subprocess.run([_which("slurmd"), "-C"], capture_output=True, text=True,
                             check=True).stdout
        line = out.splitlines()[0]
        self.node = line.split()[0].removeprefix("NodeName=")
        self.memory_mb = int(line.split("RealMemory=")[1].split()[0])
        return f"{line} NodeAddr=127.0.0.1 State=UNKNOWN"

    def _write_conf(self) -> None:
        r = self.root
        node = self._node_line()
        for d in ("state", "spool", "log"):
            (r / d).mkdir()
        self.conf.write_text(f"""{MARKER}
ClusterName=fxsmctest
SlurmctldHost={self.node}(127.0.0.1)
SlurmctldPort={_free_port()}
SlurmdPort={_free_port()}
SlurmUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket={r}/munge/munge.socket.2
MailProg=/bin/true
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
ReturnToService=2
MinJobAge={MIN_JOB_AGE_S}
StateSaveLocation={r}/state
SlurmdSpoolDir={r}/spool
SlurmctldPidFile={r}/slurmctld.pid
SlurmdPidFile={r}/slurmd.pid
SlurmctldLogFile={r}/log/slurmctld.log
SlurmdLogFile={r}/log/slurmd.log
SlurmctldDebug=info
SlurmdDebug=info
MpiDefault=none
{node}
PartitionName=test Nodes=ALL Default=YES MaxTime=INFINITE State=UP
""")

    def _install_conf(self) -> None:
        """Put the configuration where Slurm looks by default, keeping what was there."""
        conf = self.system_conf
        backup = conf.with_name(conf.name + ".fxsmc-backup")
        if conf.is_file() and conf.read_text(errors="replace").startswith(MARKER):
            # Left by a run that was killed: the original is in the backup (if there was one).
            if backup.is_file():
                backup.replace(conf)
            else:
                conf.unlink()
        if conf.exists():
            self._backup = conf.read_bytes()
            self._backup_mode = conf.stat().st_mode & 0o7777
            shutil.copy2(conf, backup)
        if not conf.parent.is_dir():
            conf.parent.mkdir(parents=True)
            self._made_etc = True
        shutil.copyfile(self.conf, conf)

    def _restore_conf(self) -> None:
        conf = self.system_conf
        if self._backup is None:
            conf.unlink(missing_ok=True)
        else:
            conf.write_bytes(self._backup)
            conf.chmod(self._backup_mode)
            conf.with_name(conf.name + ".fxsmc-backup").unlink(missing_ok=True)
        if self._made_etc:
            shutil.rmtree(conf.parent, ignore_errors=True)

    # ------------------------------------------------------------------ daemons
    def _spawn(self, *cmd: str, log: str, **kw) -> subprocess.Popen:
        out = open(self.root / "log" / log, "ab")  # noqa: SIM115 - closed with the process
        p = subprocess.Popen([_which(cmd[0]), *cmd[1:]], stdout=out, stderr=subprocess.STDOUT,
                             env=self.env, start_new_session=True, **kw)
        out.close()
        self.procs.append(p)
        return p

    def client(self, *cmd: str) -> subprocess.CompletedProcess:
        return subprocess.run([_which(cmd[0]), *cmd[1:]], capture_output=True, text=True,
                              env=self.env, timeout=30)

    def start(self) -> None:
        self._write_conf()
        if self.memory_mb < 4000:  # the profile's report job asks for 4000 MB
            raise RuntimeError(f"this machine has {self.memory_mb} MB; the profile needs 4000")
        self._install_conf()
        m = self.root / "munge"
        m.mkdir(mode=0o755)  # munged: the socket directory must be traversable by all
        key = m / "munge.key"
        key.write_bytes(os.urandom(1024))
        key.chmod(0o400)
        user = pwd.getpwnam("munge")
        for path in (m, key):
            os.chown(path, user.pw_uid, user.pw_gid)
        sock = m / "munge.socket.2"
        munged = self._spawn("munged", "--foreground", f"--socket={sock}", f"--key-file={key}",
                             f"--pid-file={m}/munged.pid", f"--log-file={m}/munged.log",
                             f"--seed-file={m}/munged.seed", log="munged.out",
                             user=user.pw_uid, group=user.pw_gid, extra_groups=[])
        _wait("munged", sock.exists, [munged])
        ctld = self._spawn("slurmctld", "-D", "-i", "-f", str(self.conf), log="slurmctld.out")
        _wait("slurmctld", lambda: self.client("scontrol", "ping").returncode == 0, [ctld])
        slurmd = self._spawn("slurmd", "-D", "-f", str(self.conf), log="slurmd.out")
        _wait("slurmd", lambda: self.client("sinfo", "-h", "-N", "-o", "%t").stdout.strip()
              == "idle", [ctld, slurmd])

    def stop(self) -> None:
        """Cancel what is left, stop the daemons (newest first) by pid, restore the config."""
        try:
            if self.procs and self.procs[0].poll() is None and len(self.procs) > 1:
                self.client("scancel", "--user", "root")
        except (OSError, subprocess.TimeoutExpired):
            pass
        for p in reversed(self.procs):
            if p.poll() is None:
                p.terminate()
                try:
                    p.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()
        self._restore_conf()

    def logs(self) -> str:
        """The daemons' logs, for a failure message."""
        text = []
        for f in sorted((self.root / "log").glob("*")) + [self.root / "munge/munged.log"]:
            if f.is_file():
                text.append(f"--- {f.name}\n{f.read_text(errors='replace')[-2000:]}")
        return "\n".join(text)


@pytest.fixture(scope="module")
def slurm_cluster() -> Iterator[Cluster]:
    reason = why_no_slurm()
    if reason:
        print(f"test_slurm skipped: {reason}")
        pytest.skip(reason)
    with open(LOCK, "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # one test cluster per machine (/etc/slurm/slurm.conf)
        root = Path(tempfile.mkdtemp(prefix="fxsmc-slurm-"))
        root.chmod(0o755)
        cluster = Cluster(root)
        try:
            t0 = time.monotonic()
            cluster.start()
            print(f"slurm cluster up in {time.monotonic() - t0:.1f} s ({root})")
            yield cluster
        except RuntimeError as exc:
            pytest.fail(f"{exc}\n{cluster.logs()}")
        finally:
            cluster.stop()
            assert all(p.poll() is not None for p in cluster.procs)
            shutil.rmtree(root, ignore_errors=True)


# ---------------------------------------------------------------------- the workflow
def _snakemake(workdir: Path, configfile: Path, extra_config: Sequence[str], args: Sequence[str],
               env: dict[str, str], timeout: float) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", "snakemake", "--snakefile", str(REPO / "Snakefile"),
           "--directory", str(workdir), "--configfile", str(configfile), *args]
    if extra_config:
        cmd += ["--config", *extra_config]
    env = dict(env, PYTHONPATH=str(REPO))
    return subprocess.run(cmd, capture_output=True, text=True, cwd=workdir, env=env,
                          timeout=timeout)


def run_workflow_locally(workdir: Path, configfile: Path,
                         extra_config: Sequence[str] = ()) -> subprocess.CompletedProcess:
    return _snakemake(workdir, configfile, extra_config, ["--cores", "2"], dict(os.environ),
                      WORKFLOW_TIMEOUT_S)


def run_workflow_on_cluster(cluster: Cluster, workdir: Path, configfile: Path,
                            extra_config: Sequence[str] = ()) -> subprocess.CompletedProcess:
    """The workflow through the SLURM profile, every job submitted to `cluster`."""
    return _snakemake(workdir, configfile, extra_config,
                      ["--profile", str(PROFILE), *CLUSTER_ARGS], cluster.env,
                      WORKFLOW_TIMEOUT_S)


def mcap_content(path: Path) -> dict:
    """Everything in a recording that identical runs share (read with the mcap library, not
    with the project's own reader): schemas, channels, messages and the metadata records
    except ``fxsmc.host`` (wall-clock time, host name, platform: differs by design)."""
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        schemas = {s.id: (s.name, s.encoding, s.data) for s in summary.schemas.values()}
        channels = {c.id: (c.topic, c.message_encoding, schemas[c.schema_id],
                           sorted(c.metadata.items())) for c in summary.channels.values()}
        messages = [(channels[m.channel_id][0], m.sequence, m.log_time, m.publish_time, m.data)
                    for _, _, m in reader.iter_messages(log_time_order=False)]
        metadata = {md.name: dict(md.metadata) for md in reader.iter_metadata()}
    assert "fxsmc.host" in metadata, f"{path}: no fxsmc.host record"
    metadata.pop("fxsmc.host")
    return {"channels": sorted(channels.values()), "messages": messages, "metadata": metadata}


def assert_same_results(local: Path, cluster: Path) -> None:
    """The results directories of two runs of one configuration hold the same results."""
    def files(res: Path, pattern: str) -> list[Path]:
        return sorted(p.relative_to(res) for p in res.glob(pattern))

    recordings = files(local, "runs/**/run.mcap")
    assert recordings and files(cluster, "runs/**/run.mcap") == recordings
    for rel in recordings:
        a, b = mcap_content(local / rel), mcap_content(cluster / rel)
        assert len(a["messages"]) == len(b["messages"]) > 0, rel
        assert a == b, f"{rel} differs between the local and the cluster run"
    metrics = files(local, "runs/**/metrics.json")
    assert len(metrics) == len(recordings) and files(cluster, "runs/**/metrics.json") == metrics
    samples = files(local, "monte_carlo/**/sample*.json")  # the Monte Carlo study's, if any
    assert files(cluster, "monte_carlo/**/sample*.json") == samples
    exact = [*metrics, *samples, Path("tables/table4.csv"), Path("tables/table4.md"),
             Path("robot/arm3.urdf")]
    if samples:  # the study's table and summary, aggregated from the samples
        exact += [Path("tables/monte_carlo.csv"), Path("tables/monte_carlo_summary.csv")]
    for rel in exact:
        assert (local / rel).read_bytes() == (cluster / rel).read_bytes(), f"{rel} differs"
    json.loads((cluster / metrics[0]).read_text())  # the files are real metrics, not empty


# The smoke workflow, and the same with a 20-sample Monte Carlo study of its two laws (short
# runs) batched 20 samples per cluster job (the profile's group `mc`).
MC_SAMPLES = 20
MONTE_CARLO = ('studies={"monte_carlo": {"laws": ["FxNTSMC", "NFTSMC2"], "params": ["paper"], '
               f'"samples": {MC_SAMPLES}, "seed": 3, "uncertainty_scale": 0.2, '
               '"duration_s": 2.2, "distributions": {"mass_rel": [-0.2, 0.2], '
               '"com_rel": [-0.2, 0.2], "inertia_rel": [-0.2, 0.2], "payload_kg": [0, 2], '
               '"friction_rel": [-0.3, 0.3], "tau_ext_amp_rel": [-0.3, 0.3], '
               '"tau_ext_phase_rad": [-3, 3], "ic_offset_rad": [-0.1, 0.1]}}}')
WORKFLOWS = [pytest.param(REPO / "workflows/smoke.yaml", (), id="smoke"),
             pytest.param(REPO / "workflows/smoke.yaml", (MONTE_CARLO,), id="monte_carlo")]


def _results_dir(configfile: Path) -> str:
    """The config's `results:` folder (the smoke config's is results/smoke)."""
    import yaml

    return yaml.safe_load(configfile.read_text())["results"]


@pytest.mark.slurm
@pytest.mark.slow
@pytest.mark.parametrize("configfile, extra_config", WORKFLOWS)
def test_workflow_on_slurm_equals_local_run(slurm_cluster, tmp_path, configfile, extra_config):
    local, remote = tmp_path / "local", tmp_path / "cluster"
    local.mkdir()
    remote.mkdir()
    t0 = time.monotonic()
    r = run_workflow_locally(local, configfile, extra_config)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    t1 = time.monotonic()
    r = run_workflow_on_cluster(slurm_cluster, remote, configfile, extra_config)
    t2 = time.monotonic()
    out = r.stdout + r.stderr
    assert r.returncode == 0, out[-5000:] + "\n" + slurm_cluster.logs()
    print(f"{configfile.name}: local {t1 - t0:.0f} s, on the Slurm cluster {t2 - t1:.0f} s")
    # every job went through Slurm and completed there (Slurm's own record), status via squeue
    ids = re.findall(r"has been submitted with SLURM jobid (\d+)", out)
    assert len(ids) >= 4, out[-3000:]  # urdf, an FMU group per law, a run group per run, ...
    q = slurm_cluster.client("squeue", "-h", "-t", "all", "-j", ",".join(ids), "-o", "%i %T")
    assert sorted(q.stdout.split()) == sorted(x for i in ids for x in (i, "COMPLETED")), q
    assert "Falling back to 'sacct'" not in out
    used = slurm_cluster.client("squeue", "-h", "-t", "all", "-j", ",".join(ids), "-o", "%M")
    print(f"{len(ids)} Slurm jobs, each running (m:ss) {' '.join(used.stdout.split())}; the rest"
          " is the plugin's status polling (every 2, 12, 22, ... s after a submission)")
    res = _results_dir(configfile)
    assert (remote / res / "report/report.html").is_file()
    assert_same_results(local / res, remote / res)
    if extra_config:  # the Monte Carlo study: every sample, batched into few cluster jobs
        assert len(list((remote / res).glob("monte_carlo/*/paper/sample*.json"))) == 2 * MC_SAMPLES
        mc_jobs = re.findall(r"SLURM jobid (\d+) \(log: \S*/group_mc_", out)  # group_<name>/
        assert len(mc_jobs) == 2, out[-3000:]  # 40 samples, 20 per cluster job
        print(f"Monte Carlo: {2 * MC_SAMPLES} samples in {len(mc_jobs)} cluster job(s)")


# ---------------------------------------------------------------------- fast checks of the harness
def test_missing_slurm_is_named(monkeypatch):
    monkeypatch.setattr(sys.modules[__name__], "SBIN", "/nonexistent")
    reason = why_no_slurm()
    assert reason and "munged, slurmctld, slurmd" in reason and ".ci/setup" in reason


@pytest.mark.parametrize("before", [None, b"ClusterName=site\n"])
def test_system_config_is_restored(tmp_path, before):
    """What was at the system path before (or its absence, and its mode) comes back, also
    after a killed run left the test's own configuration there."""
    system = tmp_path / "etc/slurm/slurm.conf"
    if before is not None:
        system.parent.mkdir(parents=True)
        system.write_bytes(before)
        system.chmod(0o640)
    for killed in (False, True):
        cluster = Cluster(tmp_path, system_conf=system)
        cluster.conf.write_text(f"{MARKER}\nClusterName=fxsmctest\n")
        cluster._install_conf()
        assert system.read_text() == cluster.conf.read_text()
        if not killed:
            cluster._restore_conf()
        else:  # the next run cleans up after the killed one, then restores the original
            again = Cluster(tmp_path, system_conf=system)
            again._install_conf()
            again._restore_conf()
        if before is None:
            assert not system.exists() and not list(system.parent.glob("*"))
        else:
            assert system.read_bytes() == before and system.stat().st_mode & 0o777 == 0o640
            assert not system.with_name("slurm.conf.fxsmc-backup").exists()
