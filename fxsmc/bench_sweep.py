"""The sweep timings of `fxsmc bench` (`sweep_1core_s`, `sweep_2core_s`, `results_mb`,
`sweep_runs`; `full_2core_s`, `full_results_mb`): the default workflow (some of its
studies, or all of it) through Snakemake in a scratch directory, with a progress line per
finished job. Kept apart from fxsmc/bench.py, which times one run.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
# What sweep_1core_s / sweep_2core_s time: the paper's studies, whatever else the default
# config holds (the FMI system, Monte Carlo: keys of their own)
PAPER_STUDIES = ("paper_case", "uncertainty", "initial_condition",
                 "initial_condition_equal_gain", "ik_branch", "beta")


def check_studies(studies: list[str]) -> None:
    """ValueError unless `studies` is a non-empty list of studies of workflows/config.yaml."""
    import yaml

    known = yaml.safe_load((REPO / "workflows/config.yaml").read_text())["studies"]
    unknown = sorted(set(studies) - set(known))
    if not studies or unknown:
        raise ValueError(f"unknown or no studies {unknown}; workflows/config.yaml has "
                         f"{sorted(known)}")


def _tree_mb(path: Path) -> float:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file()) / 1e6


def sweep_config(studies: list[str] | None = None) -> dict:
    """The default config with only the paper's studies (`PAPER_STUDIES`), or `studies`."""
    import yaml

    cfg = yaml.safe_load((REPO / "workflows/config.yaml").read_text())
    if studies:
        check_studies(studies)
    else:
        studies = [s for s in PAPER_STUDIES if s in cfg["studies"]]
    cfg["studies"] = {s: cfg["studies"][s] for s in studies}
    return cfg


def sweep_runs(studies: list[str] | None = None) -> int:
    """`sweep_runs`: how many runs `sweep_seconds` times (the runs of its config)."""
    from cosim.sweep import expand

    return len(expand(sweep_config(studies)))


def sweep_seconds(cores: int, studies: list[str] | None = None, *,
                  log=None) -> tuple[float, float]:
    """(wall time of the paper's studies of the default sweep (`PAPER_STUDIES`), from an
    empty directory to the report, on `cores`; the size of its results/ in MB). `studies`:
    these studies of the config instead. `log`
    gets one line per finished job (jobs and runs done so far, the time)."""
    return timed_sweep(sweep_config(studies), cores, log=log, label=f"sweep, {cores} core(s)")


def full_seconds(cores: int = 2, *, log=None, cfg: dict | None = None,
                 workdir: str | Path | None = None) -> tuple[float, float]:
    """(`full_2core_s`, `full_results_mb`): the whole default config (every study, the
    Monte Carlo and FMI-system ones included) from an empty directory, FMU builds included,
    on `cores`; everything it wrote under results/ in MB. `cfg`: another config (tests)."""
    import yaml

    if cfg is None:
        cfg = yaml.safe_load((REPO / "workflows/config.yaml").read_text())
    return timed_sweep(cfg, cores, log=log, label=f"full, {cores} core(s)", workdir=workdir)


# Snakemake's progress, which `--quiet rules` keeps (it hides the per-job announcements).
_JOBS_DONE = re.compile(r"^(\d+) of (\d+) steps \(\d+%\) done")


def _runs_done(results: Path) -> int:
    """Runs finished so far: their metrics.json, written last by a run's job (a batch of
    runs is one job: its runs are counted as they land)."""
    return sum(1 for _ in (results / "runs").glob("**/metrics.json"))


def timed_sweep(cfg: dict, cores: int, *, log=None, label: str = "sweep",
                workdir: str | Path | None = None) -> tuple[float, float]:
    """Run the workflow on the config `cfg` in a scratch directory (or `workdir`, kept):
    (wall time in s, size of its results/ in MB). Snakemake's progress goes to `log` as it
    comes, one line per finished job: "<label>: 12/60 jobs, 9/52 runs done, 45 s"."""
    import collections
    import contextlib

    import yaml

    from cosim.sweep import expand

    n_runs = len(expand(cfg))
    with (contextlib.nullcontext(str(workdir)) if workdir is not None
          else tempfile.TemporaryDirectory()) as tmp:
        results = Path(tmp) / cfg.get("results", "results")
        path = Path(tmp) / "bench.yaml"
        path.write_text(yaml.safe_dump(cfg))
        cmd = [sys.executable, "-m", "snakemake", "--snakefile", str(REPO / "Snakefile"),
               "--directory", tmp, "--cores", str(cores), "--quiet", "rules",
               "--configfile", str(path)]
        env = dict(os.environ, PYTHONPATH=str(REPO))
        tail: collections.deque[str] = collections.deque(maxlen=60)
        t0 = time.perf_counter()
        with subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                              text=True, env=env) as proc:
            assert proc.stderr is not None
            for line in proc.stderr:
                tail.append(line)
                m = _JOBS_DONE.match(line)
                if m and log is not None:
                    log(f"  {label}: {m[1]}/{m[2]} jobs, {_runs_done(results)}/{n_runs} runs done, "
                        f"{time.perf_counter() - t0:.0f} s")
        dt = time.perf_counter() - t0
        if proc.returncode != 0:
            raise RuntimeError("the benchmark sweep failed:\n" + "".join(tail)[-2000:])
        size = _tree_mb(results)
    return dt, size
