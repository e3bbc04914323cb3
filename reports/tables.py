"""Table 4 from the per-run metrics files: results/tables/table4.csv and table4.md.

table4.csv has one row per run: law, params, ic, scale, rmse_ex, rmse_ey, rmse_ez, rmse_e1,
rmse_e2, rmse_e3 (the contract; rmse_e4... for a larger arm), sliding_bound_s, the other
metrics flattened per joint (settle_s_1, peak_tau_1, chattering_1, observer_rmse_1,
initial_error_1, ...), status, reason, param_set, studies, path, initial_error_norm.
table4.md puts the paper's Table 4 beside ours for the paper case (s = 0.2, p(0) of the
paper, both parameter sets).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pandas as pd

from controllers.params import LAWS
from plant.files import atomic_write_text
from reports.paper_values import TABLE4, TABLE4_COLUMNS

KEY_COLUMNS = ["law", "params", "ic", "scale"]
# the paper's order (baselines, then the proposed law), then every other registered law
LAW_ORDER = {law: i for i, law in enumerate(
    ("NFTSMC1", "NFTSMC2", "FxNTSMC", *(k for k in LAWS if k not in TABLE4)))}
NOT_IN_PAPER = "not in the paper"


def joint_indices(names, prefix: str = "rmse_e") -> list[int]:
    """The joint numbers i that `names` (a frame's columns, a row's index) has `<prefix><i>`
    entries for: the recordings' joint count, not a fixed 3."""
    names = names.columns if hasattr(names, "columns") else names
    found = [str(c)[len(prefix):] for c in names if str(c).startswith(prefix)]
    return sorted(int(i) for i in found if i.isdigit())


def fmt_number(x) -> str:
    """The one number format of the tables and the report: 3 significant digits,
    scientific below 1e-3 and from 1e5 up ("3.74e-4"), "—" for a missing value."""
    if x is None or isinstance(x, bool):
        return "—" if x is None else str(x)
    try:
        v = float(x)
    except (TypeError, ValueError):
        return str(x)
    if math.isnan(v):
        return "—"
    if math.isinf(v):
        return "∞" if v > 0 else "−∞"
    v = float(f"{v:.3g}")  # round first: 0.0099996 is 0.0100, 999.6 is 1000
    if v == 0.0:
        return "0"
    a = abs(v)
    if a < 1e-3 or a >= 1e5:
        mantissa, exp = f"{v:.2e}".split("e")
        return f"{mantissa}e{int(exp)}"
    decimals = max(0, 2 - math.floor(math.log10(a)))
    return f"{v:.{decimals}f}"


def _flatten(m: dict) -> dict:
    row = {k: m.get(k) for k in (*KEY_COLUMNS, *TABLE4_COLUMNS)}
    # joints beyond the three of Table 4 (a generated arm) follow the contract's columns
    extra = sorted((k for k in m if k.startswith("rmse_e") and k[6:].isdigit()
                    and k not in row), key=lambda k: int(k[6:]))
    row.update({k: m[k] for k in extra})
    row["sliding_bound_s"] = m.get("sliding_bound_s")
    for key in ("settle_s", "peak_tau", "chattering", "observer_rmse", "initial_error"):
        vals = m.get(key)
        if isinstance(vals, list):
            for i, v in enumerate(vals):
                row[f"{key}_{i + 1}"] = v
    row["status"] = m.get("status")
    row["reason"] = m.get("reason", "")
    return row


def table4_frame(metrics_files: list[str | Path], runs: dict | None = None) -> pd.DataFrame:
    """One row per metrics file. `runs` maps a run key (law/params/ic/s<scale>) to studies."""
    rows = []
    for path in metrics_files:
        m = json.loads(Path(path).read_text(encoding="utf-8"))
        row = _flatten(m)
        key = Path(path).parent.relative_to(Path(path).parents[4]).as_posix()
        row["param_set"] = m.get("params")  # the named set
        row["params"] = key.split("/")[1]  # the run's label (set plus overrides)
        row["ic"] = key.split("/")[2]
        row["studies"] = ",".join(runs[key]) if runs and key in runs else ""
        row["path"] = str(Path(path).parent / "run.mcap")
        rows.append(row)
    df = pd.DataFrame(rows)
    if df.empty:
        return df
    e0 = [f"initial_error_{i}" for i in joint_indices(df, "initial_error_")]
    # ||e1(0)|| (rad), the x axis of the initial-condition study, from each recording
    df["initial_error_norm"] = (df[e0].astype(float) ** 2).sum(axis=1, min_count=1) ** 0.5
    df["_order"] = df["law"].map(lambda law: LAW_ORDER.get(law, len(LAW_ORDER)))
    df = df.sort_values(["_order", "params", "ic", "scale"]).drop(columns="_order")
    return df.reset_index(drop=True)


def in_study(df: pd.DataFrame, study: str) -> pd.DataFrame:
    """The rows of the runs that belong to `study` (the studies column is comma-separated)."""
    if df.empty or "studies" not in df:
        return df.iloc[0:0]
    mask = df["studies"].fillna("").astype(str).str.split(",").apply(lambda s: study in s)
    return df[mask]


def table4_markdown(df: pd.DataFrame) -> str:
    """The paper's Table 4 next to ours for the paper case, one block per parameter set."""
    head = "| law | source | " + " | ".join(
        c.replace("rmse_", "RMSE(") + ")" for c in TABLE4_COLUMNS) + " |"
    sep = "|" + "---|" * (len(TABLE4_COLUMNS) + 2)
    lines = ["# Table 4: RMSE over [2, 20] s (m for e_x, e_y, e_z; rad for e_1, e_2, e_3)", "",
             "Paper case (the `paper_case` study): s = 0.2, p(0) = (-1.6, -1, -0.5) rad, "
             "20 s, h = 1 ms.", ""]
    case = in_study(df, "paper_case")
    # the paper's laws always; a law the paper does not have (CTC) when it was run
    laws = [law for law in LAW_ORDER
            if law in TABLE4 or (not case.empty and (case["law"] == law).any())]
    for pset in ("paper", "equal-gain"):
        lines += [f"## Parameter set `{pset}`", "", head, sep]
        for law in laws:
            paper = TABLE4.get(law, (None,) * len(TABLE4_COLUMNS))
            source = "paper" if law in TABLE4 else f"paper: {NOT_IN_PAPER}"
            lines.append(f"| {law} | {source} | " + " | ".join(fmt_number(v) for v in paper)
                         + " |")
            row = case[(case["law"] == law) & (case["param_set"] == pset)]
            if row.empty:
                lines.append(f"| {law} | ours | " + " | ".join("not run" for _ in paper) + " |")
            elif row.iloc[0]["status"] != "completed":
                lines.append(f"| {law} | ours ({row.iloc[0]['params']}) | "
                             f"{row.iloc[0]['status']}: {row.iloc[0]['reason']} |")
            else:
                r = row.iloc[0]
                lines.append(f"| {law} | ours ({r['params']}) | "
                             + " | ".join(fmt_number(r[c]) for c in TABLE4_COLUMNS) + " |")
        lines.append("")
    lines += ["The paper lists one parameter set (Table 3); `equal-gain` gives the proposed "
              "law the baselines' switching gain 13.1, so its rows compare our runs only.", ""]
    if "CTC" in laws:
        lines += ["CTC (computed-torque control) is not in the paper: its `paper` set is "
                  "matched to the baselines' convergence, `equal-gain` to their peak torque "
                  "(the report's deviations give the rule).", ""]
    branch = in_study(df, "ik_branch")
    if not branch.empty:
        lines += ["## The same case on the front/up IK branch (`ik_branch` study)", "",
                  "| law | set | " + head.split("| source | ")[1], sep]
        for _, r in branch.iterrows():
            vals = (" | ".join(fmt_number(r[c]) for c in TABLE4_COLUMNS)
                    if r["status"] == "completed" else f"{r['status']}: {r['reason']}")
            lines.append(f"| {r['law']} | {r['params']} | {vals} |")
        lines.append("")
    return "\n".join(lines)


def write_tables(metrics_files: list[str | Path], csv_path: str | Path, md_path: str | Path,
                 runs: dict | None = None) -> pd.DataFrame:
    df = table4_frame(metrics_files, runs)
    atomic_write_text(csv_path, df.to_csv(index=False))
    atomic_write_text(md_path, table4_markdown(df))
    return df
