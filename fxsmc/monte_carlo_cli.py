"""`fxsmc monte-carlo`: a few Monte Carlo samples without Snakemake.

    fxsmc monte-carlo --law NFTSMC2 --samples 5 --out DIR [--params paper] [--seed 0]
                      [--duration T] [--via python|fmu] [--config FILE]

The study is the config's `studies.monte_carlo` (default: the checkout's
workflows/config.yaml; its distributions, uncertainty scale, initial condition, defaults and
gains), with the laws, sets, sample count, seed and duration the options give. Each sample
is the workflow's own step (`fxsmc.monte_carlo_sample_step.run_sample`: the same scenario, the same
file), so sample i here is sample i of the workflow with the same study: written to
DIR/monte_carlo/<law>/<set>/sample<i:05d>.json, then DIR/monte_carlo.csv and
DIR/monte_carlo_summary.csv / .md (reports.monte_carlo), the summary printed. One progress
line per sample on stderr.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

from fxsmc.usage import UsageError, check_out


def add_parser(sub) -> None:
    from controllers.params import LAWS, PARAM_SETS

    p = sub.add_parser(
        "monte-carlo", help="run a few Monte Carlo samples (sampled robots) without Snakemake",
        description="Simulate N sampled robots per law and set (the workflow's Monte Carlo "
                    "study and sample step), write each sample's JSON, the samples table and "
                    "its summary under --out, and print the summary.")
    p.add_argument("--law", action="append", choices=LAWS, metavar="LAW",
                   help=f"a law ({', '.join(LAWS)}; repeatable; default: the study's)")
    p.add_argument("--params", action="append", choices=PARAM_SETS, metavar="SET",
                   help="a parameter set (repeatable; default: the study's)")
    p.add_argument("--samples", type=int, required=True, metavar="N",
                   help="samples per law and set")
    p.add_argument("--seed", type=int, metavar="S", help="the study's seed (default: the "
                   "config's)")
    p.add_argument("--duration", type=float, metavar="T", help="seconds per sample (default: "
                   "the config's, 20)")
    p.add_argument("--via", choices=("python", "fmu"),
                   help="the controller: the law's FMU (default, built into the cache on "
                        "first use) or the CasADi function in process")
    p.add_argument("--config", metavar="FILE", help="the workflow config to take the study "
                   "from (default: workflows/config.yaml of the checkout)")
    p.add_argument("--out", required=True, metavar="DIR", help="folder to write into")
    p.set_defaults(func=cmd_monte_carlo)


def _mapping(path: Path, where: str, value) -> None:
    if value is not None and not isinstance(value, dict):
        kind = {"str": "text", "list": "a list", "int": "a number", "float": "a number",
                "bool": "true/false"}.get(type(value).__name__, type(value).__name__)
        raise UsageError(f"--config {path}: {where} is {kind}, not a mapping of keys (as in "
                         f"workflows/config.yaml)")


def _config(args: argparse.Namespace) -> dict:
    from cosim.monte_carlo import MONTE_CARLO_STUDY
    from cosim.sweep import load_config
    from filerules import REPO_ROOT

    path = Path(args.config) if args.config else REPO_ROOT / "workflows" / "config.yaml"
    if not path.is_file():
        raise UsageError(f"--config {path}: no such file" if args.config else
                         f"no {path} (an installed copy): give --config FILE")
    try:
        cfg = load_config(path)
    except Exception as exc:  # yaml's errors: the file is not a config
        raise UsageError(f"--config {path}: not a YAML config "
                         f"({str(exc).splitlines()[0]})") from None
    # a YAML file that is a string or a list, or a key that is one, is not a config: say so
    # rather than fail on .get
    _mapping(path, "the file", cfg)
    cfg = cfg or {}
    _mapping(path, "studies", cfg.get("studies"))
    _mapping(path, f"studies.{MONTE_CARLO_STUDY}",
             (cfg.get("studies") or {}).get(MONTE_CARLO_STUDY))
    _mapping(path, "defaults", cfg.get("defaults"))
    study = dict(((cfg or {}).get("studies") or {}).get(MONTE_CARLO_STUDY) or {})
    if not study:
        raise UsageError(f"--config {path}: no studies.{MONTE_CARLO_STUDY}")
    from cosim.monte_carlo import MAX_SAMPLES

    if args.samples < 1:
        raise UsageError(f"--samples {args.samples}: must be >= 1")
    if args.samples > MAX_SAMPLES:  # the study's own rule, named by the flag
        raise UsageError(f"--samples {args.samples}: must be at most {MAX_SAMPLES} (per law "
                         f"and set; more is a week of a 100-core cluster)")
    study["samples"] = args.samples
    for key, value in (("laws", args.law), ("params", args.params), ("seed", args.seed),
                       ("duration_s", args.duration)):
        if value is not None:
            study[key] = sorted(set(value), key=value.index) if isinstance(value, list) else value
    defaults = dict(cfg.get("defaults") or {})
    if args.via is not None:
        defaults["via"] = args.via
    return {**cfg, "defaults": defaults, "studies": {MONTE_CARLO_STUDY: study}}


def cmd_monte_carlo(args: argparse.Namespace) -> int:
    from cosim.monte_carlo import MonteCarloError, study_from_config
    from filerules import atomic_write_text
    from fxsmc.monte_carlo_sample_step import run_sample, sample_json
    from reports.metrics import TABLE4_WINDOW_S
    from reports.monte_carlo import summary_markdown, write_samples_table, write_summary

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out} is a file; give a folder")
    check_out("--out", out)
    if args.duration is not None and not math.isfinite(args.duration):
        raise UsageError(f"--duration {args.duration:g}: must be finite")
    if args.duration is not None and not args.duration >= TABLE4_WINDOW_S[0] + 0.002:
        raise UsageError(f"--duration {args.duration:g}: the metrics window starts at "
                         f"{TABLE4_WINDOW_S[0]:g} s; give at least "
                         f"{TABLE4_WINDOW_S[0] + 0.002:g} s")
    try:
        study = study_from_config(_config(args))
    except MonteCarloError as exc:
        raise UsageError("; ".join(exc.problems)) from None
    jobs = study.samples_list()
    files = []
    t_start = time.perf_counter()
    for k, (law, pset, i) in enumerate(jobs, start=1):
        t0 = time.perf_counter()
        doc, result = run_sample(study.job_spec(law, pset, i))
        path = study.path(out, law, pset, i)
        atomic_write_text(path, sample_json(doc))
        files.append(str(path))
        left = (time.perf_counter() - t_start) / k * (len(jobs) - k)
        print(f"[{k}/{len(jobs)}] {law} {pset} sample {i}: {result.status} "
              f"({time.perf_counter() - t0:.1f} s; about {left:.0f} s left)", file=sys.stderr,
              flush=True)
    table = out / "monte_carlo.csv"
    write_samples_table(files, table)
    summary = write_summary(table, out / "monte_carlo_summary.csv",
                            out / "monte_carlo_summary.md")
    text = summary_markdown(summary)
    print(text.split("\n## ")[0].rstrip())  # the success table; the medians are in the .md
    print(f"wrote {len(files)} samples under {out / 'monte_carlo'}, {table}, "
          f"{out / 'monte_carlo_summary.csv'} and .md")
    return 0
