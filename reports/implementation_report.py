"""The report's section "Beyond the paper: sampling, delay, noise and encoder", read from the
files the implementation rule wrote beside Table 4 (`<tables>/implementation.csv`,
`implementation_delay.csv`) and the figures `<figures>/implementation_<axis>.png`, and,
for the explanation of the Jacobi master's result, the `fmi_system` study's
`<results>/system/system.csv` when it is there.

    section = implementation_section(config, table_csv, figures_dir)

The section is shown only when the configuration has the study; configured but without its
table, it says so.
"""

from __future__ import annotations

import base64
import math
from pathlib import Path

import pandas as pd

from reports.implementation import (
    AXES,
    CHATTERING_RULE,
    ROBUSTNESS_RULE,
    STUDY,
    _value_text,
    case_label,
    implementation_verdicts,
)
from reports.numbers import fmt_column, fmt_number

TABLE_NAME = "implementation.csv"
DELAY_NAME = "implementation_delay.csv"
CAPTIONS = {
    "step_s": "The controller period h ∈ {0.5, 1, 2, 5} ms with the plant's substep held at "
    "0.1 ms (h / 0.1 ms PyBullet steps per controller step); log axes.",
    "delay_steps": "A measurement-to-torque delay of d controller steps (the torque applied "
    "over [t_k, t_k+1] is the one computed from the measurement of t_{k−d}; 0 before the "
    "first one reaches the plant).",
    "noise": "White Gaussian noise on the measured q and dq, σ_dq = 100 σ_q, the same "
    "sequence (seed 0) for every law; \"0\" is the noise-free centre, drawn one decade "
    "left of the smallest σ behind the break mark.",
    "encoder_counts": "An encoder of N counts per revolution (q quantised to 2π/N, dq the "
    "backward difference of the quantised q over h, no dq sensor); \"none\" is the exact "
    "measurement of the centre, the encoder coarsening to the right.",
}
COMMON_CAPTION = ("Left: the worst joint's RMSE over Table 4's window ([2, 20] s for 20 s "
                  "runs); right: the chattering index (total variation of τ per second over "
                  "the same window, summed over the "
                  "joints). A line per law and set (FxNTSMC's equal-gain set dotted, open "
                  "markers); a run that did not complete is a cross at the top of both "
                  "panels in its law's colour. Every other field is the paper case's.")


def implementation_configured(config: dict) -> bool:
    studies = config.get("studies") or {}
    return isinstance(studies, dict) and bool(studies.get(STUDY))


def _img(path: Path) -> str | None:
    if not path.is_file():
        return None
    return "data:image/png;base64," + base64.b64encode(path.read_bytes()).decode("ascii")


def _table(df: pd.DataFrame) -> list[dict]:
    """One block per axis: {axis, title, rows: [{case, value, status, rmse, chattering,
    cls}]}, one number format per column over the whole study."""
    rmse = iter(fmt_column(list(df["rmse_worst"])))
    chat = iter(fmt_column(list(df["chattering"])))
    blocks: dict[str, dict] = {}
    for _, r in df.iterrows():
        b = blocks.setdefault(r["axis"], {"axis": r["axis"], "title": AXES.get(
            r["axis"], (r["axis"],))[0], "rows": []})
        done = r["status"] == "completed"
        b["rows"].append({"case": r["case"], "value": _value_text(r["axis"], r["value"]),
                          "status": r["status"] if done else f"{r['status']}: {r['reason']}",
                          "rmse": next(rmse), "chattering": next(chat),
                          "cls": "" if done else "bad"})
    return [blocks[a] for a in AXES if a in blocks] + [
        b for a, b in blocks.items() if a not in AXES]


def _pct(v) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "—"
    return "∞" if math.isinf(float(v)) else f"{fmt_number(100 * float(v))} %"


def delay_explanation(delay: pd.DataFrame | None, system: pd.DataFrame | None) -> list[dict]:
    """Per law and set: the Jacobi master's worst difference to our master (system.csv:
    `rel_diff`, `rel_diff_key`), what the d = 1 run changes against d = 0 on that same
    metric, and the d = 1 run's own largest change. Metrics named as in system.csv
    (chattering[3], rmse_ez, ...)."""
    if delay is None or delay.empty:
        return []
    out = []
    for (law, pset), d in delay.groupby(["law", "params"], sort=False):
        by_key = dict(zip(d["metric"], d["rel_diff"], strict=True))
        worst = max(by_key, key=lambda k: by_key[k])
        row = {"case": case_label(law, pset), "jacobi_key": "", "jacobi": "—",
               "d1_same": "—", "d1_key": worst, "d1": _pct(by_key[worst])}
        if system is not None and not system.empty:
            j = system[(system["law"] == law) & (system["params"] == pset)
                       & (system["via"] == "ssp-jacobi")]
            if not j.empty and isinstance(j.iloc[0]["rel_diff_key"], str):
                key = j.iloc[0]["rel_diff_key"]
                row.update(jacobi_key=key, jacobi=_pct(j.iloc[0]["rel_diff"]),
                           d1_same=_pct(by_key.get(key)))
        out.append(row)
    return out


def implementation_section(config: dict, table_csv: str | Path, figures_dir: str | Path
                           ) -> dict:
    """The template's `implementation` entry: {configured, present, tables, figures,
    verdicts, robustness_rule, chattering_rule, delay, system_present, table_name}."""
    out = {"configured": implementation_configured(config), "present": False, "tables": [],
           "figures": [], "verdicts": [], "robustness_rule": ROBUSTNESS_RULE,
           "chattering_rule": CHATTERING_RULE, "delay": [], "system_present": False,
           "table_name": TABLE_NAME}
    if not out["configured"]:
        return out
    path = Path(table_csv).with_name(TABLE_NAME)
    if not path.is_file():
        return out
    df = pd.read_csv(path)
    if df.empty:
        return out
    out["present"] = True
    out["tables"] = _table(df)
    for v in implementation_verdicts(df):
        out["verdicts"].append({"case": case_label(v.law, v.param_set),
                                "effect": AXES[v.axis][2], "robustness": v.robustness,
                                "robustness_evidence": v.robustness_evidence,
                                "chattering": v.chattering,
                                "chattering_evidence": v.chattering_evidence})
    for axis in AXES:
        src = _img(Path(figures_dir) / f"implementation_{axis}.png")
        if src is not None:
            out["figures"].append({"id": f"impl-{axis.replace('_', '-')}",
                                   "title": f"Beyond the paper: {AXES[axis][0]}",
                                   "caption": f"{CAPTIONS[axis]} {COMMON_CAPTION}",
                                   "src": src})
    delay_path = Path(table_csv).with_name(DELAY_NAME)
    delay = pd.read_csv(delay_path) if delay_path.is_file() else None
    system_csv = Path(config.get("results", "results")) / "system" / "system.csv"
    system = pd.read_csv(system_csv) if system_csv.is_file() else None
    out["system_present"] = system is not None
    out["delay"] = delay_explanation(delay, system)
    return out
