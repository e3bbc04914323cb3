"""The Monte Carlo study's workflow steps that read: the per-sample table, its summary and
the figures (called by workflows/scripts/mc_*.py). A sample file that is not what the
study's jobs write stops the step with one line naming the file and the key (in the log
too), and nothing is written."""

from __future__ import annotations

from pathlib import Path

from filerules import append_log as _log


def _fail(log: str, exc: Exception):
    _log(log, f"FAILED: {exc}")
    raise SystemExit(str(exc))


def mc_table_step(sample_files: list[str], csv: str, log: str) -> None:
    """results/tables/monte_carlo.csv from every sample file of the study."""
    from reports.monte_carlo import MonteCarloError, write_samples_table

    try:
        df = write_samples_table(sample_files, csv)
    except MonteCarloError as exc:
        _fail(log, exc)
    _log(log, f"{len(df)} samples ({df['law'].nunique() if len(df) else 0} laws) -> {csv}")


def mc_summary_step(samples_csv: str, csv: str, md: str, log: str) -> None:
    """monte_carlo_summary.csv and .md (success rate, medians, bootstrap intervals)."""
    from reports.monte_carlo import write_summary

    summary = write_summary(samples_csv, csv, md)
    _log(log, f"{len(summary)} law/set groups -> {csv}, {md}")


def mc_figures_step(samples_csv: str, sets: list[str], outdir: str, log: str,
                    config: dict | None = None) -> None:
    """The three Monte Carlo figures of each parameter set in `sets` (config: the
    workflow's, for its `figures: {dpi: N}`)."""
    from reports.figures import configure
    from reports.monte_carlo import read_samples_table
    from reports.monte_carlo_figures import all_figures

    configure(config)

    df = read_samples_table(samples_csv)
    set_col = "param_set" if "param_set" in df else "params"
    missing = [s for s in sets if not (df[set_col] == s).any()]
    if missing:
        _fail(log, ValueError(f"{samples_csv} has no sample of the set {missing[0]!r}"))
    written = [p for s in sets for p in all_figures(df, s, Path(outdir))]
    _log(log, f"{len(written)} figure files for {', '.join(sets)} -> {outdir}")
