"""The report side of the workflow: the functions its scripts call (metrics, tables, figures,
report). They read recordings and the files made from them only: nothing here simulates,
and nothing imports `plant` or `fmus` (the reference, the initial errors and the gains come
from each recording's channels and metadata)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from filerules import append_log as _log


def metrics_step(mcap: str, out: str, log: str) -> None:
    """Metrics of one recording. A run too short for Table 4's window uses its last 80 %
    (said in the log and in window_s); a broken recording fails the job with the reason.
    (The workflow's runs get theirs from their simulate job: `reports.metrics.write_metrics`
    of the run in memory, the same file.)"""
    from cosim.recording import RecordingError, read_metadata
    from reports.metrics import metrics_from_mcap, with_fallback, write_metrics

    try:
        m = with_fallback(
            lambda w: metrics_from_mcap(mcap, w),
            lambda: read_metadata(mcap)["fxsmc.run"]["scenario"]["duration_s"], log)
    except RecordingError as exc:
        _log(log, f"FAILED: {exc}")  # never metrics from a partial or damaged recording
        raise
    write_metrics(m, out, log)


def tables_step(metrics_files: list[str], runs_json: str, csv: str, md: str, log: str) -> None:
    from reports.tables import write_tables

    df = write_tables(metrics_files, csv, md, json.loads(runs_json))
    _log(log, f"{len(df)} runs -> {csv}, {md}")


def _frames(path):
    from cosim.recording import read_run

    return read_run(path)


def _completed(path) -> bool:
    from cosim.recording import read_metadata

    status = read_metadata(path)["fxsmc.run"].get("status", {})
    return isinstance(status, dict) and status.get("status") == "completed"


def _label(path) -> str:
    """The run's set with its overrides ('paper-K26'), from the scenario it recorded."""
    from cosim.labels import set_label
    from cosim.recording import read_metadata

    scenario = read_metadata(path)["fxsmc.run"]["scenario"]
    return set_label(scenario["params"], scenario.get("param_overrides") or {})


def set_title(pset: str, mcaps: dict[str, str]) -> str:
    """The title of a set's figures: the set, then each law whose gains change it, with its
    label ('paper gains (Table 3); NFTSMC2: paper-K26'); mcaps: '<law>/<set>' -> path."""
    from reports.figures import SET_TITLES, group_title

    labels = {k.split("/")[0]: _label(p) for k, p in mcaps.items() if k.split("/")[1] == pset}
    return group_title(SET_TITLES.get(pset, pset), pset, labels)


def paper_figures_step(mcaps: dict[str, str], outdir: str, log: str,
                       config: dict | None = None) -> None:
    """Figures 3-8 from the paper-case recordings; mcaps: '<law>/<set>' -> path. Only the
    sets among the keys are drawn (the workflow runs one job per set). The titles name the
    set with every law's overrides, read from the recordings (`set_title`). config: the
    workflow's (its `figures: {dpi: N}`)."""
    from reports import figures as F
    from reports import observer_figures as OF

    F.configure(config)
    out = Path(outdir)
    present = {k.split("/")[1] for k in mcaps}
    for pset in [p for p in ("paper", "equal-gain") if p in present]:
        from controllers.params import LAWS

        keys = [f"{law}/{pset}" for law in LAWS if f"{law}/{pset}" in mcaps]
        skipped = [k for k in keys if not _completed(mcaps[k])]
        if skipped:
            _log(log, f"left out of the figures (did not complete): {skipped}")
        runs = {k.split("/")[0]: _frames(mcaps[k]) for k in keys if k not in skipped}
        if not runs:
            _placeholder_figures(out, pset, skipped)
            if pset == "paper":
                _observer_placeholders(out, mcaps)
            continue
        suffix = "" if pset == "paper" else "_equal-gain"
        # the figures' `pset` is only their title: the set with the laws' overrides
        shown = set_title(pset, {k: mcaps[k] for k in keys})
        if pset == "paper":
            if "FxNTSMC" in runs:
                fx = set_title(pset, {"FxNTSMC/paper": mcaps["FxNTSMC/paper"]})  # its own
                OF.fig3_velocity(runs["FxNTSMC"], out / "fig3", pset=fx)
                OF.fig4_uncertainty(runs["FxNTSMC"], out / "fig4", pset=fx)
            else:
                _observer_placeholders(out, mcaps)
        F.fig5_path3d(runs, out / f"fig5{suffix}", pset=shown)
        F.fig6_cartesian_errors(runs, out / f"fig6{suffix}", pset=shown)
        F.fig7_joint_errors(runs, out / f"fig7{suffix}", pset=shown)
        F.fig8_torques(runs, out / f"fig8{suffix}", pset=shown)
        _log(log, f"figures 5-8 for {shown}: {sorted(runs)}")


def _placeholder_figures_named(out: Path, names: list[str], what: str,
                               text: str | None = None) -> None:
    """Figures that say why they are empty: `what` did not complete, or `text`."""
    import matplotlib.pyplot as plt

    from reports import figures as F

    for name in names:
        fig, ax = plt.subplots(figsize=(6, 1.5))
        ax.axis("off")
        ax.text(0.5, 0.5, text or f"no completed run of {what} to plot (see Failed runs)",
                ha="center", va="center", fontsize=9)
        F.save(fig, out / name)


FXNTSMC_NOT_RUN = "FxNTSMC/paper: not run (the paper case has no FxNTSMC run)"


def _observer_placeholders(out: Path, mcaps: dict[str, str]) -> None:
    """Figures 3 and 4 without a completed FxNTSMC/paper run: it stopped, or never ran."""
    _placeholder_figures_named(out, ["fig3", "fig4"], "FxNTSMC/paper",
                               text=None if "FxNTSMC/paper" in mcaps else FXNTSMC_NOT_RUN)


def _placeholder_figures(out: Path, pset: str, skipped: list[str]) -> None:
    """Every run of a set failed: the figure files still appear (Snakemake expects them),
    saying so instead of plotting partial data."""
    names = ["fig3", "fig4", "fig5", "fig6", "fig7", "fig8"] if pset == "paper" else [
        f"fig{i}_equal-gain" for i in (5, 6, 7, 8)]
    _placeholder_figures_named(out, names, ", ".join(skipped))


def study_figures_step(table_csv: str, outdir: str, log: str, config: dict | None = None
                       ) -> None:
    """The sweep figures from table4.csv (which carries each run's ||e1(0)|| and bound)."""
    import pandas as pd

    from reports import figures as style
    from reports import sweep_figures as F

    style.configure(config)

    df = pd.read_csv(table_csv)
    out = Path(outdir)
    F.rmse_vs_scale(df, out / "rmse_vs_scale")
    from reports.tables import in_study

    ic_df = pd.concat([in_study(df, s) for s in ("paper_case", "initial_condition",
                                                 "initial_condition_equal_gain")])
    ic_df = ic_df.drop_duplicates(subset=["law", "params", "ic", "scale"])
    F.settle_vs_initial_error(ic_df, out / "settle_vs_ic")
    F.beta_sensitivity(df, out / "beta_sensitivity")
    _log(log, f"study figures from {len(df)} runs")


def _delta_rms(mcaps: dict[str, str], window=None) -> dict[str, float]:
    """RMS of the true lumped uncertainty delta_i over Table 4's window (rad/s^2), keyed
    '<set>/<joint>', from the FxNTSMC paper-case recordings."""
    from reports.metrics import TABLE4_WINDOW_S

    window = TABLE4_WINDOW_S if window is None else window
    out = {}
    for pset in ("paper", "equal-gain"):
        key = f"FxNTSMC/{pset}"
        if key not in mcaps or not _completed(mcaps[key]):
            continue
        un = _frames(mcaps[key])["/uncertainty"]
        t = un["t"].to_numpy()
        w = (t >= window[0]) & (t <= window[1])
        if w.sum() < 2:
            w = t >= 0.2 * t[-1]
        n = sum(1 for c in un.columns if c.startswith("delta["))
        for i in range(1, n + 1):
            d = un[f"delta[{i}]"].to_numpy()[w]
            out[f"{pset}/{i}"] = float(math.sqrt(float(np.mean(d**2))))
    return out


def _animations(mcaps: dict[str, str]) -> dict[str, dict | None]:
    """The arms' animation of each set from its completed paper-case recordings."""
    from reports.animation import arm_animation

    out = {}
    for pset in ("paper", "equal-gain"):
        runs = {k.split("/")[0]: p for k, p in mcaps.items()
                if k.split("/")[1] == pset and _completed(p)}
        out[pset] = arm_animation(runs, pset) if runs else None
    return out


def report_step(table_csv: str, figures_dir: str, mcaps: dict[str, str], config: dict,
                out_html: str, log: str, any_run: str | None = None) -> None:
    """The HTML report. mcaps: the paper case's recordings ('<law>/<set>' -> path), none when
    the config leaves the paper case out; the provenance is that of one of them, else of
    `any_run` (any recording of the config)."""
    from cosim.recording import read_metadata
    from reports.report import build_report

    any_run = next(iter(mcaps.values()), any_run)
    meta = read_metadata(any_run)
    run, host = meta["fxsmc.run"], meta.get("fxsmc.host", {})
    provenance = {"git_commit": run.get("git_commit", "unknown"),
                  "versions": run.get("versions", {}),
                  "host": ", ".join(f"{k}={v}" for k, v in sorted(host.items()))}
    build_report(table_csv=table_csv, figures_dir=figures_dir, provenance=provenance,
                 delta_rms=_delta_rms(mcaps), config=config, out_html=out_html,
                 animations=_animations(mcaps))
    _log(log, f"wrote {out_html}")
