"""The tests' Snakemake: one parser of the jobs Snakemake announces, and dry runs done once
per session for every distinct dry run, shared by files and pytest-xdist workers.

A `snakemake -n` costs seconds of CPU (importing Snakemake, parsing the Snakefile's ~125
rules, building the DAG), and several tests plan the same workflow in an empty directory
(the default config, the smoke config). `snakemake(args, cwd)` runs `python -m snakemake
*args` in `cwd`; a dry run (`-n`) in a directory that holds no Snakemake state is run once
into a file cache of the session (conftest.py points $FXSMC_TEST_DRY_RUNS at one directory
for every worker) and each later caller gets its stdout, stderr and exit status.

A cached dry run can never outlive what it depends on: its name hashes the command (with
the directory written as a placeholder), the environment's PYTHONPATH and FXSMC_*
variables, the content of every file named on the command line and of every file in the
directory, and `workflow_key()`: every file of the checkout the workflow reads or runs
(Snakefile, workflows/, profiles/, the packages' sources) with Snakemake's and Python's
versions. A directory holding `.snakemake/` or more than a few files is planned afresh.

    plan = planned_outputs(snakemake(["-n", "--configfile", cfg], cwd=tmp_path).stdout)
    plan["report"]   # -> ["results/report/report.html", ...]
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import pickle
import re
import subprocess
import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

from filerules import atomic_write_bytes, build_once

REPO = Path(__file__).resolve().parents[1]
CACHE_ENV = "FXSMC_TEST_DRY_RUNS"
# What a plan can depend on: the workflow and every package its Snakefile imports or its
# code inputs list (workflows/code_inputs.py), and the package metadata.
WORKFLOW_FILES = ("Snakefile", "pyproject.toml")
WORKFLOW_DIRS = ("workflows", "profiles", "controllers", "cosim", "filerules", "fmus",
                 "fxsmc", "plant", "reports", "foxglove")
SKIPPED_PARTS = {"__pycache__", "node_modules"}
# A directory with more files than this is a workflow's state, not a config beside it.
MAX_DIR_FILES = 20
CWD_TOKEN = "\0cwd\0"


# ------------------------------------------------------------------------- the parser


@dataclass(frozen=True)
class Job:
    """One job block of Snakemake's output (``rule X:`` / ``    output: a, b`` /
    ``    jobid: 4``): its rule, its outputs in Snakemake's order, its id (None when the
    block names none)."""

    rule: str
    outputs: tuple[str, ...]
    jobid: int | None


_RULE_RE = re.compile(r"(?:local)?rule (\S+):")


def jobs(text: str) -> list[Job]:
    """The job blocks of a Snakemake run's or dry run's output, in order (`all` too: a job
    without outputs)."""
    found, rule, outputs, jobid = [], None, (), None

    def close():
        if rule is not None:
            found.append(Job(rule, outputs, jobid))

    for line in text.splitlines():
        if m := _RULE_RE.fullmatch(line.rstrip()):
            close()
            rule, outputs, jobid = m.group(1), (), None
        elif rule is not None and line.startswith("    "):
            key, _, value = line.strip().partition(": ")
            if key == "output":
                outputs = tuple(v.strip() for v in value.split(","))
            elif key == "jobid":
                jobid = int(value)
        else:
            close()
            rule = None
    close()
    return found


def planned_outputs(text: str) -> dict[str, list[str]]:
    """rule -> every output of its jobs (each job's outputs in Snakemake's order, the jobs in
    the order announced); a rule whose jobs have no outputs (`all`) maps to []."""
    plan: dict[str, list[str]] = {}
    for job in jobs(text):
        plan.setdefault(job.rule, []).extend(job.outputs)
    return plan


def planned_recordings(text: str) -> list[str]:
    """The run.mcap files among the outputs of the runs' batch jobs (rules simulate_*)."""
    return [o for rule, outs in planned_outputs(text).items() if rule.startswith("simulate_")
            for o in outs if o.endswith("/run.mcap")]


def planned_inputs(text: str) -> dict[str, list[str]]:
    """rule -> every input of its jobs, from the ``    input: a, b`` line of each job block
    of a dry run (the jobs in the order announced; a job without inputs adds nothing)."""
    plan: dict[str, list[str]] = {}
    rule = None
    for line in text.splitlines():
        head = line.strip()
        if m := _RULE_RE.fullmatch(head):
            rule = m.group(1)
            plan.setdefault(rule, [])
        elif rule is not None and head.startswith("input:"):
            plan[rule].extend(p.strip() for p in head[len("input:"):].split(","))
    return plan


# --------------------------------------------------------------------- the dry-run cache


def _files(root: Path) -> list[Path]:
    out = [root / name for name in WORKFLOW_FILES if (root / name).is_file()]
    for name in WORKFLOW_DIRS:
        out += sorted(p for p in (root / name).rglob("*")
                      if p.is_file() and not SKIPPED_PARTS & set(p.parts))
    return out


def sources_hash(root: Path) -> str:
    """A hash of the workflow's files in the checkout `root` (WORKFLOW_FILES and every file
    under WORKFLOW_DIRS, by path and content) and of this file (hex)."""
    h = hashlib.sha256(Path(__file__).read_bytes())
    for path in _files(root):
        h.update(path.relative_to(root).as_posix().encode() + b"\0" + path.read_bytes()
                 + b"\0")
    return h.hexdigest()


def workflow_key(root: Path = REPO) -> str:
    """`sources_hash(root)` with Snakemake's and Python's versions (hex); REPO's once per
    process (the tests edit only copies of the workflow)."""
    if Path(root).resolve() == REPO:
        return _repo_key()
    return _key(sources_hash(Path(root)))


@functools.cache
def _repo_key() -> str:
    return _key(sources_hash(REPO))


def _key(sources: str) -> str:
    from importlib.metadata import version

    return hashlib.sha256(json.dumps([sources, version("snakemake"), sys.version]).encode()
                          ).hexdigest()


def _dir_state(cwd: Path) -> list[list[str]] | None:
    """The files of `cwd` (relative path, content hash), or None when it holds Snakemake's
    state or more than MAX_DIR_FILES files (not a fresh directory: no cache)."""
    if (cwd / ".snakemake").exists():
        return None
    state = []
    for p in sorted(cwd.rglob("*")):
        if p.is_file():
            state.append([p.relative_to(cwd).as_posix(),
                          hashlib.sha256(p.read_bytes()).hexdigest()])
            if len(state) > MAX_DIR_FILES:
                return None
    return state


def dry_run_key(args: Sequence[str], cwd: Path, env: dict[str, str]) -> str | None:
    """The cache name of `snakemake *args` run in `cwd` with `env` (hex), or None when it
    is not a dry run or its directory is not fresh or it names another directory outside
    the checkout (what the plan depends on would not be in the key)."""
    if "-n" not in args and "--dry-run" not in args:
        return None
    state = _dir_state(cwd)
    if state is None:
        return None
    named = []
    for a in args:
        p = Path(a) if os.path.isabs(a) else cwd / a
        if p.is_file():
            named.append([a, hashlib.sha256(p.read_bytes()).hexdigest()])
        elif p.is_dir() and p.resolve() != cwd.resolve() and REPO not in (
                p.resolve(), *p.resolve().parents):
            return None
    text = json.dumps({"args": [a.replace(str(cwd), CWD_TOKEN) for a in args],
                       "env": {k: v for k, v in sorted(env.items())
                               if k == "PYTHONPATH" or k.startswith("FXSMC_")},
                       "named": named, "cwd": state, "workflow": workflow_key()})
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def _run(args: Sequence[str], cwd: Path, env: dict[str, str], timeout: float | None = None
         ) -> subprocess.CompletedProcess:
    """`python -m snakemake *args`: forked from this process when it can import what that
    command would (`_can_fork`), else a new interpreter."""
    if _can_fork(env):
        return _forked(list(args), cwd, env, timeout)
    return subprocess.run([sys.executable, "-m", "snakemake", *args], capture_output=True,
                          text=True, cwd=cwd, env=env, timeout=timeout)


def _python_path(env: dict[str, str]) -> list[str]:
    return [e for e in env.get("PYTHONPATH", "").split(os.pathsep) if e]


def _can_fork(env: dict[str, str]) -> bool:
    """Whether a child forked from here can be what a new interpreter with `env` is: its
    PYTHONPATH names directories (the checkout, or a copy of it that `_import_from` puts
    first) and none holds a sitecustomize or usercustomize, which only a new interpreter
    runs at its start."""
    entries = _python_path(env)
    return hasattr(os, "fork") and bool(entries) and all(
        Path(e).is_dir() and not (Path(e) / "sitecustomize.py").exists()
        and not (Path(e) / "usercustomize.py").exists() for e in entries)


def _import_from(entries: list[str]) -> None:
    """In a forked child: import the project from `entries` (e.g. an edited copy of the
    checkout) as a new interpreter with PYTHONPATH=`entries` would: they go first on
    sys.path, and the modules this process imported from the checkout or from them are
    forgotten (the installed libraries stay, as they are the same files)."""
    import importlib

    roots = [REPO.resolve(), *(Path(e).resolve() for e in entries)]
    installed = Path(sys.prefix).resolve()  # a virtual environment may lie in the checkout
    for name, module in list(sys.modules.items()):
        file = getattr(module, "__file__", None)
        path = Path(file).resolve() if file else None
        if path and not path.is_relative_to(installed) and any(
                path.is_relative_to(r) for r in roots):
            del sys.modules[name]
    sys.path[:0] = entries
    importlib.invalidate_caches()


def _forked(args: list[str], cwd: Path, env: dict[str, str], timeout: float | None = None
            ) -> subprocess.CompletedProcess:
    """Snakemake's command line (`snakemake.cli.main`) in a child forked from this process,
    with `cwd`, `env`, no stdin and its stdout and stderr in files: what `python -m
    snakemake` does, without importing Snakemake again (about 1 s of CPU each time). The
    child never returns into pytest: it runs only the exit handlers Snakemake registers."""
    import atexit
    import importlib.util
    import tempfile
    import traceback

    import snakemake.cli

    main_file = importlib.util.find_spec("snakemake.__main__").origin  # its argv[0]

    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        sys.stdout.flush(), sys.stderr.flush()
        pid = os.fork()
        if pid == 0:  # the child
            code = 1
            try:
                atexit._clear()  # the parent's (pytest's) exit handlers are not the child's
                null = os.open(os.devnull, os.O_RDONLY)
                os.dup2(null, 0), os.dup2(out.fileno(), 1), os.dup2(err.fileno(), 2)
                sys.stdin = open(0, closefd=False)
                sys.stdout = open(1, "w", closefd=False, buffering=1)
                sys.stderr = open(2, "w", closefd=False, buffering=1)
                os.chdir(cwd)
                os.environ.clear()
                os.environ.update(env)
                if _python_path(env) != [str(REPO)]:
                    _import_from(_python_path(env))
                sys.argv = [main_file, *args]
                try:
                    snakemake.cli.main(args)
                    code = 0
                except SystemExit as stop:
                    if stop.code is None or isinstance(stop.code, int):
                        code = stop.code or 0
                    else:  # as the interpreter does with a message
                        print(stop.code, file=sys.stderr)
                        code = 1
                except BaseException:
                    traceback.print_exc()
                atexit._run_exitfuncs()
            except BaseException:
                traceback.print_exc()
            finally:
                try:
                    sys.stdout.flush(), sys.stderr.flush()
                finally:
                    os._exit(code)
        status = _wait(pid, timeout, args)
        out.seek(0), err.seek(0)
        return subprocess.CompletedProcess([sys.executable, "-m", "snakemake", *args],
                                           os.waitstatus_to_exitcode(status),
                                           out.read().decode(), err.read().decode())


def _wait(pid: int, timeout: float | None, args: list[str]) -> int:
    """The child's wait status; past `timeout` seconds it is killed (TimeoutExpired)."""
    if timeout is None:
        return os.waitpid(pid, 0)[1]
    import signal
    import time

    end = time.monotonic() + timeout
    while True:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            return status
        if time.monotonic() > end:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            raise subprocess.TimeoutExpired(["snakemake", *args], timeout)
        time.sleep(0.05)


def snakemake(args: Iterable[str], cwd: Path, env: dict[str, str] | None = None,
              timeout: float | None = None) -> subprocess.CompletedProcess:
    """`python -m snakemake *args` in `cwd` (env: os.environ with PYTHONPATH = the checkout
    unless given); a dry run in a fresh directory comes from the session's cache when
    $FXSMC_TEST_DRY_RUNS names one (its stdout and stderr with `cwd` put back in).
    Forked from this process (`_forked`), Snakemake sees the modules as they are here: call
    it with nothing of the project monkeypatched."""
    args, cwd = [str(a) for a in args], Path(cwd)
    env = dict(os.environ, PYTHONPATH=str(REPO)) if env is None else env
    cache = os.environ.get(CACHE_ENV)
    key = dry_run_key(args, cwd, env) if cache else None
    if key is None:
        return _run(args, cwd, env, timeout)

    def build(path: Path) -> None:
        r = _run(args, cwd, env, timeout)
        fields = [r.returncode, r.stdout.replace(str(cwd), CWD_TOKEN),
                  r.stderr.replace(str(cwd), CWD_TOKEN)]
        atomic_write_bytes(path, pickle.dumps(fields))

    code, out, err = pickle.loads(build_once(Path(cache) / f"{key}.pickle", build).read_bytes())
    return subprocess.CompletedProcess([sys.executable, "-m", "snakemake", *args], code,
                                       out.replace(CWD_TOKEN, str(cwd)),
                                       err.replace(CWD_TOKEN, str(cwd)))
