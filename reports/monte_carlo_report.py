"""The report's "Monte Carlo" section: its summary tables, figures and verdict, read from
the files the Monte Carlo rules wrote beside Table 4 (`<tables>/monte_carlo_summary.csv`)
and under the figures (`<figures>/monte_carlo/`).

The section is shown only when the configuration has the study (a stale summary of an
earlier configuration is never reported); configured but without its summary, it says so.
"""

from __future__ import annotations

import base64
from pathlib import Path

import pandas as pd

from reports.claims import ROBUSTNESS_RULE, claim_robustness
from reports.monte_carlo import BOOT_RESAMPLES, FIGURE_NAMES, METRICS, SUCCESS_RULE
from reports.tables import LAW_ORDER, fmt_column

SUMMARY_NAME = "monte_carlo_summary.csv"
FIGURES_SUBDIR = "monte_carlo"
CAPTIONS = {
    "distributions": "Worst-joint RMSE over Table 4's window and the slowest joint's settling "
    "time of every sampled robot, per law (boxes: quartiles and median of the runs with a "
    "value, whiskers 5–95 %, points: the runs; log scale); the diamond is the median of all "
    "the runs as the table gives it (a run without a value counts as ∞; \"median ∞\" when "
    "more than half have none); under each law the count with a value, and the strips above "
    "(shown only when some run has no value) count the diverged and never-settled runs.",
    "rmse_vs_parameter": "Worst-joint RMSE against the drawn parameter with the largest "
    "|Spearman ρ| with it (a diverged run ranked above every other), chosen per law and named "
    "with its ρ in each panel's title; a log axis only when the RMSE spans a decade; diverged "
    "runs in a strip above (only when a run diverged).",
    "success_vs_perturbation": "Success rate per bin of the sampled robot's perturbation size "
    "(the largest |u| of its relative draws: each mass, centre of mass, inertia, friction "
    "and external torque is the nominal value × (1 + u)); bins of equal count over all the "
    "samples, n samples per bin and law; points with Wilson 95 % intervals, not joined "
    "(a few samples per bin show no trend).",
}
TITLES = {"distributions": "Monte Carlo: distributions",
          "rmse_vs_parameter": "Monte Carlo: RMSE against the most influential parameter",
          "success_vs_perturbation": "Monte Carlo: success against the perturbation size"}


def monte_carlo_configured(config: dict) -> bool:
    """Whether the configuration runs the Monte Carlo study (a `monte_carlo` block at the
    top level or under `studies:`)."""
    studies = config.get("studies") or {}
    return bool(config.get("monte_carlo") or (isinstance(studies, dict)
                                              and studies.get("monte_carlo")))


def _img(path: Path) -> str | None:
    if not path.is_file():
        return None
    return "data:image/png;base64," + base64.b64encode(path.read_bytes()).decode("ascii")


def _rows(summary: pd.DataFrame) -> tuple[list[dict], list[dict]]:
    """The success and metrics tables' rows. One number format per column (`fmt_column`):
    the success rates and their interval ends together, and each metric's medians,
    intervals and ranges together (one metric, one unit, one format)."""
    order = summary.assign(_o=summary["law"].map(lambda law: LAW_ORDER.get(law, 99)))
    order = order.sort_values(["params", "_o", "law"], kind="stable")
    rates = list(order["success_rate"]) + list(order["success_lo"]) + list(order["success_hi"])
    text = fmt_column(rates)
    k = len(order)
    success = [{"law": r["law"], "params": r["params"], "n": int(r["n"]),
                "completed": int(r["n_completed"]), "success": int(r["n_success"]),
                "rate": text[i], "interval": f"{text[k + i]} – {text[2 * k + i]}"}
               for i, (_, r) in enumerate(order.iterrows())]
    metrics = []
    for col, label, unit, inf in METRICS:
        if f"{col}_median" not in summary:
            continue
        rows = [r for _, r in order.iterrows() if int(r[f"{col}_n"]) > 0]  # e.g. no observer
        keys = ("median", "ci_lo", "ci_hi", "p05", "p95")
        text = fmt_column([r[f"{col}_{key}"] for key in keys for r in rows])
        cell = {key: text[j * len(rows):(j + 1) * len(rows)] for j, key in enumerate(keys)}
        for i, r in enumerate(rows):
            metrics.append({
                "metric": f"{label} ({unit})", "law": r["law"], "params": r["params"],
                "n": int(r[f"{col}_n"]), "median": cell["median"][i],
                "ci": f"{cell['ci_lo'][i]} – {cell['ci_hi'][i]}",
                "range": f"{cell['p05'][i]} – {cell['p95'][i]}", "inf": inf})
    return success, metrics


def monte_carlo_section(config: dict, table_csv: str | Path, figures_dir: str | Path) -> dict:
    """The template's `monte_carlo` entry: {configured, present, rule, resamples, success,
    metrics, figures, verdict, verdict_rule}; verdict is None when the study is not
    configured."""
    out = {"configured": monte_carlo_configured(config), "present": False,
           "rule": SUCCESS_RULE, "verdict_rule": ROBUSTNESS_RULE,
           "resamples": BOOT_RESAMPLES, "success": [], "metrics": [], "figures": [],
           "verdict": None, "summary_name": SUMMARY_NAME}
    if not out["configured"]:
        return out
    path = Path(table_csv).with_name(SUMMARY_NAME)
    summary = pd.read_csv(path) if path.is_file() else None
    out["verdict"] = claim_robustness(summary)
    if summary is None or summary.empty:
        return out
    out["present"] = True
    out["success"], out["metrics"] = _rows(summary)
    figdir = Path(figures_dir) / FIGURES_SUBDIR
    # one figure per named set (a law's overrides are in its title and in the tables' labels)
    for pset in sorted(summary["param_set" if "param_set" in summary else "params"].unique()):
        for name in FIGURE_NAMES:
            src = _img(figdir / f"{name}_{pset}.png")
            if src is not None:
                out["figures"].append({"id": f"mc-{name.replace('_', '-')}-{pset}",
                                       "title": f"{TITLES[name]}, {pset}",
                                       "caption": CAPTIONS[name], "src": src})
    return out
