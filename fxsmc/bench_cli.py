"""`fxsmc bench`: what a run costs (fxsmc/bench.py), its flags and their checks."""

from __future__ import annotations

import argparse
from pathlib import Path

from fxsmc.usage import UsageError, check_out


def add_parser(sub) -> None:
    p = sub.add_parser(
        "bench", help="time a 20 s paper-case run against the bare parts",
        description="Benchmark (not a test): PyBullet alone (the floor), the FMU's per-step "
                    "cost, full runs via the FMU and via python with and without recording, "
                    "the default sweep on 1 and 2 cores, peak memory. Prints ratios to the "
                    "floor; medians of --repeats runs. The sweep takes several minutes; "
                    "--sweep-studies paper_case times a subset: the paper case, each law "
                    "and set once.")
    p.add_argument("--json", metavar="PATH", help="also write the figures as JSON")
    p.add_argument("--repeats", type=int, default=3, metavar="N", help="runs per figure (3)")
    p.add_argument("--no-sweep", action="store_true", help="skip the sweep timings")
    p.add_argument("--sweep-studies", metavar="S,...",
                   help="time only these studies of workflows/config.yaml "
                        "(default: the paper's studies)")
    p.add_argument("--no-mc", action="store_true",
                   help="skip the Monte Carlo samples-per-hour timings")
    p.add_argument("--mc-samples", type=int, metavar="N",
                   help="Monte Carlo samples per law and set to time (default: the study's)")
    p.add_argument("--no-full", action="store_true",
                   help="skip timing the whole default reproduction on 2 cores")
    p.add_argument("--full-dir", metavar="DIR",
                   help="run the whole default reproduction in DIR (new or empty) and keep "
                        "it: its results/report/report.html is the report of the timed run")
    p.set_defaults(func=_cmd_bench)


def _cmd_bench(args: argparse.Namespace) -> int:
    from fxsmc.bench import main_bench

    if args.repeats < 1:
        raise UsageError(f"--repeats {args.repeats}: must be >= 1")
    if args.json is not None and Path(args.json).is_dir():
        raise UsageError(f"--json {args.json} is a directory; give a file such as bench.json")
    # checked before the benchmark's half hour, not when its figures are written
    for option, path in (("--json", args.json), ("--full-dir", args.full_dir)):
        if path is not None:
            check_out(option, path)
    studies = None
    if args.sweep_studies is not None and args.no_sweep:
        raise UsageError("--sweep-studies: not with --no-sweep")
    if args.sweep_studies is not None:
        from fxsmc.bench_sweep import check_studies

        studies = [s for s in args.sweep_studies.split(",") if s]
        try:
            check_studies(studies)
        except ValueError as exc:
            raise UsageError(f"--sweep-studies {args.sweep_studies}: {exc}") from None
    if args.mc_samples is not None and (args.no_mc or args.mc_samples < 1):
        raise UsageError(f"--mc-samples {args.mc_samples}: must be >= 1 (and not with --no-mc)")
    if args.full_dir is not None:
        d = Path(args.full_dir)
        if args.no_full:
            raise UsageError("--full-dir: not with --no-full")
        if d.exists() and (not d.is_dir() or any(d.iterdir())):
            raise UsageError(f"--full-dir {args.full_dir}: must be a new or empty directory "
                             "(the timed run starts from nothing)")
    return main_bench(args.json, args.repeats, not args.no_sweep, studies, not args.no_mc,
                      args.mc_samples, full=not args.no_full, full_dir=args.full_dir)
