"""`fxsmc bench`'s Monte Carlo figures: samples per hour on 1 and 2 cores, disk per sample.

    mc_samples_per_hour_1core   samples of the default study (workflows/config.yaml,
    mc_samples_per_hour_2core   `studies.monte_carlo`, `samples` per law and set) through
                                Snakemake (`snakemake --cores C monte_carlo`) in a scratch
                                directory, the FMUs built beforehand and not timed: ten
                                samples are one job (one Python process; each sample its
                                simulation, the metrics from memory, the JSON file)
    mc_cpu_s_per_sample         CPU time (user + system, Snakemake's own included) per sample
    mc_cpu_per_sample_s         on 1 core: 3600 / it is what one idle core does per hour,
                                whatever else the machine was doing while it was measured
                                (one figure under two names; the second is issue 22's)
    mc_kb_per_sample            what a sample leaves on disk: its JSON and its log (kB)
    mc_samples_timed            how many samples were timed (per core count)
    mc_projection_10000         hours for 10,000 samples per law and set of the default
                                study on 2 cores, and the disk they take (MB)
`--no-mc` skips them; `--mc-samples N` times N samples per law and set instead.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _snakemake(workdir: Path, configfile: Path, cores: int, *targets: str) -> None:
    # the targets first: --configfile takes every value after it
    cmd = [sys.executable, "-m", "snakemake", *targets, "--snakefile", str(REPO / "Snakefile"),
           "--directory", str(workdir), "--cores", str(cores), "--quiet", "all",
           "--configfile", str(configfile)]
    env = dict(os.environ, PYTHONPATH=str(REPO))
    r = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if r.returncode != 0:
        raise RuntimeError("the Monte Carlo benchmark failed:\n"
                           + (r.stdout + r.stderr)[-2000:])


def _children_cpu_s() -> float:
    import resource

    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _sample_bytes(results: Path) -> int:
    paths = [*results.glob("monte_carlo/**/*.json"), *results.glob("logs/monte_carlo/**/*")]
    return sum(p.stat().st_size for p in paths if p.is_file())


def mc_bench(samples: int | None = None, *, log=print, cfg: dict | None = None) -> dict:
    """The figures of the module docstring (`samples`: per law and set; default the study's;
    `cfg`: another config with a Monte Carlo study instead of the default one, for tests)."""
    import yaml

    from cosim.monte_carlo import study_from_config
    from filerules import atomic_write_text

    if cfg is None:
        cfg = yaml.safe_load((REPO / "workflows/config.yaml").read_text())
    cfg = dict(cfg)
    study_cfg = dict(cfg["studies"]["monte_carlo"])
    if samples is not None:
        study_cfg["samples"] = int(samples)
    cfg["studies"] = {"monte_carlo": study_cfg}
    study = study_from_config(cfg)
    assert study is not None
    n = len(study.samples_list())
    out: dict = {"mc_samples_timed": n}
    with tempfile.TemporaryDirectory(prefix="fxsmc-bench-mc-") as tmp:
        work = Path(tmp)
        configfile = work / "mc.yaml"
        atomic_write_text(configfile, yaml.safe_dump(cfg))
        fmus = ([f"results/fmus/{law}.validation.txt" for law in study.laws]
                if study.defaults.get("via", "fmu") == "fmu" else [])
        if fmus:
            log(f"  Monte Carlo: building {len(fmus)} FMU(s) (not timed)")
            _snakemake(work, configfile, 2, *fmus)
        for cores in (1, 2):
            for sub in ("monte_carlo", "logs/monte_carlo"):
                shutil.rmtree(work / "results" / sub, ignore_errors=True)
            t0, cpu0 = time.perf_counter(), _children_cpu_s()
            _snakemake(work, configfile, cores, "monte_carlo")
            dt, cpu = time.perf_counter() - t0, _children_cpu_s() - cpu0
            out[f"mc_samples_per_hour_{cores}core"] = 3600.0 * n / dt
            if cores == 1:
                out["mc_cpu_s_per_sample"] = out["mc_cpu_per_sample_s"] = cpu / n
            log(f"  Monte Carlo: {n} samples on {cores} core(s) in {dt:.0f} s")
        out["mc_kb_per_sample"] = _sample_bytes(work / "results") / n / 1e3
    per_study = 10_000 * len(study.laws) * len(study.params)
    out["mc_projection_10000"] = {
        "samples": per_study, "laws": list(study.laws), "params": list(study.params),
        "hours_2core": per_study / out["mc_samples_per_hour_2core"],
        "disk_mb": per_study * out["mc_kb_per_sample"] / 1e3}
    return out


def mc_table(res: dict) -> list[str]:
    if "mc_samples_per_hour_1core" not in res:
        return []
    p = res["mc_projection_10000"]
    return [f"Monte Carlo ({res['mc_samples_timed']} samples of the default study, ten per "
            f"job): {res['mc_samples_per_hour_1core']:.0f} samples/h on 1 core, "
            f"{res['mc_samples_per_hour_2core']:.0f} on 2 cores; "
            f"{res['mc_kb_per_sample']:.1f} kB per sample; CPU "
            f"{res['mc_cpu_s_per_sample']:.1f} s per sample "
            f"({3600 / res['mc_cpu_s_per_sample']:.0f} samples/h per idle core)",
            f"projection: 10,000 samples per law and set ({p['samples']} for "
            f"{', '.join(p['laws'])} x {', '.join(p['params'])}) take {p['hours_2core']:.1f} h "
            f"on 2 cores and {p['disk_mb']:.0f} MB"]
