"""Table 4 from the per-run metrics files: results/tables/table4.csv and table4.md.

table4.csv has one row per run: law, params, ic, scale, rmse_ex, rmse_ey, rmse_ez, rmse_e1,
rmse_e2, rmse_e3 (the contract; rmse_e4... for a larger arm), sliding_bound_s, the other
metrics flattened per joint (settle_s_1, peak_tau_1, chattering_1, observer_rmse_1,
initial_error_1, ...), status, reason, param_set, studies, path, initial_error_norm, and
for the paper-case runs ours/paper of each Table 4 column (paper_ratio_rmse_ex, ...); then
window_start_s and window_end_s (the samples the metrics used; added last, so that every
earlier column keeps its place).
table4.md puts the paper's Table 4 beside ours for the paper case (s = 0.2, p(0) of the
paper, both parameter sets).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path

import pandas as pd

import controllers  # controllers.LAWS: the registry, read at each use
from controllers.params import PAPER_LAWS
from filerules import atomic_write_text
from reports.numbers import (  # noqa: F401  (re-exported: the tables' format)
    _finite,
    column_is_scientific,
    fmt_column,
    fmt_columns,
    fmt_number,
)
from reports.paper_values import TABLE4, TABLE4_COLUMNS

KEY_COLUMNS = ["law", "params", "ic", "scale"]


class _LawOrder(Mapping):
    """law -> its row's rank: the paper's laws in Table 4's order (the baselines, then the
    proposed law), then every other registered law; from the registry at each use, so a law
    registered after this module was imported has its place."""

    def _ranks(self) -> dict[str, int]:
        laws = (*TABLE4, *(k for k in controllers.LAWS if k not in PAPER_LAWS))
        return {law: i for i, law in enumerate(laws)}

    def __getitem__(self, law: str) -> int:
        return self._ranks()[law]

    def __iter__(self):
        return iter(self._ranks())

    def __len__(self) -> int:
        return len(self._ranks())


LAW_ORDER = _LawOrder()
NOT_IN_PAPER = "not in the paper"


def joint_indices(names, prefix: str = "rmse_e") -> list[int]:
    """The joint numbers i that `names` (a frame's columns, a row's index) has `<prefix><i>`
    entries for: the recordings' joint count, not a fixed 3."""
    names = names.columns if hasattr(names, "columns") else names
    found = [str(c)[len(prefix):] for c in names if str(c).startswith(prefix)]
    return sorted(int(i) for i in found if i.isdigit())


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
    window = m.get("window_s")  # the samples the metrics used (None: a run that stopped)
    row["window_start_s"], row["window_end_s"] = window if window else (None, None)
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
    df = add_paper_ratios(df.reset_index(drop=True))
    return df[[c for c in df.columns if c not in WINDOW_COLUMNS] + list(WINDOW_COLUMNS)]


WINDOW_COLUMNS = ("window_start_s", "window_end_s")  # table4.csv's last columns


def in_study(df: pd.DataFrame, study: str) -> pd.DataFrame:
    """The rows of the runs that belong to `study` (the studies column is comma-separated)."""
    if df.empty or "studies" not in df:
        return df.iloc[0:0]
    mask = df["studies"].fillna("").astype(str).str.split(",").apply(lambda s: study in s)
    return df[mask]


RATIO_PREFIX = "paper_ratio_"  # table4.csv's ours/paper columns: paper_ratio_rmse_ex, ...


def paper_ratio(law: str, col: str, value) -> float:
    """Our value over the paper's Table 4 value of `law` and `col` (NaN without either)."""
    v = _finite(value)
    paper = TABLE4.get(law)
    if v is None or paper is None or col not in TABLE4_COLUMNS:
        return math.nan
    return v / paper[TABLE4_COLUMNS.index(col)]


def add_paper_ratios(df: pd.DataFrame) -> pd.DataFrame:
    """The ours/paper columns (`RATIO_PREFIX` + each Table 4 column) of the paper-case
    runs (the `paper_case` study, the case Table 4 is of); NaN for every other run."""
    case = set(in_study(df, "paper_case").index)
    for col in TABLE4_COLUMNS:
        df[RATIO_PREFIX + col] = [paper_ratio(r["law"], col, r[col]) if i in case
                                  and r["status"] == "completed" else math.nan
                                  for i, r in df.iterrows()]
    return df


def _stopped_cells(r) -> str:
    """The value cells of a run that did not complete: its status and reason in the first
    (the reason's '|', as in '|dq| = ...', escaped: it would split the Markdown row),
    '—' in the others."""
    reason = str(r["reason"]).replace("|", "\\|")
    return " | ".join([f"{r['status']}: {reason}"] + ["—"] * (len(TABLE4_COLUMNS) - 1))


def table4_markdown(df: pd.DataFrame) -> str:
    """The paper's Table 4 next to ours for the paper case, one block per parameter set;
    each of our rows followed by its ours/paper ratio. One number format per column."""
    head = "| law | source | " + " | ".join(
        c.replace("rmse_", "RMSE(") + ")" for c in TABLE4_COLUMNS) + " |"
    sep = "|" + "---|" * (len(TABLE4_COLUMNS) + 2)
    from reports.case_labels import case_labels

    said = case_labels(in_study(df, "paper_case"))  # what the paper case ran, its window
    lines = [f"# Table 4: RMSE over {said.window_text} (m for e_x, e_y, e_z; rad for e_1, "
             "e_2, e_3)", "", said.md_line, ""]
    if said.warning:
        lines += [f"**{said.warning}**", ""]
    case = in_study(df, "paper_case")
    # the paper's laws always; a law the paper does not have (CTC) when it was run
    laws = [law for law in LAW_ORDER
            if law in TABLE4 or (not case.empty and (case["law"] == law).any())]
    # ours/paper in one format per column over both sets' blocks (as the report's table):
    # "1.15e1" in one block and "11.5" in the other read as different kinds of number
    done = case[case["status"] == "completed"]
    keys = [(pset, law) for pset in ("paper", "equal-gain") for law in laws
            if law in TABLE4 and not done[(done["law"] == law)
                                          & (done["param_set"] == pset)].empty]
    ratio_rows = []
    for pset, law in keys:
        r = done[(done["law"] == law) & (done["param_set"] == pset)].iloc[0]
        ratio_rows.append([paper_ratio(law, c, r[c]) for c in TABLE4_COLUMNS])
    ratio_of = dict(zip(keys, fmt_columns(ratio_rows), strict=True))
    for pset in ("paper", "equal-gain"):
        lines += [f"## Parameter set `{pset}`", "", head, sep]
        numbers, labels, ratios, texts = [], [], [], {}
        for law in laws:
            paper = TABLE4.get(law)
            if paper is None:  # a law the paper does not have (CTC): a row of "—"
                paper = (None,) * len(TABLE4_COLUMNS)
                texts[len(labels)] = (f"| {law} | paper | {NOT_IN_PAPER} | "
                                      + " | ".join("—" for _ in paper[1:]) + " |")
                labels.append(None)
            else:
                labels.append((law, "paper"))
                numbers.append(list(paper))
            row = case[(case["law"] == law) & (case["param_set"] == pset)]
            if row.empty:
                texts[len(labels)] = f"| {law} | ours | " + " | ".join(
                    "not run" for _ in paper) + " |"
                labels.append(None)
            elif row.iloc[0]["status"] != "completed":
                texts[len(labels)] = (f"| {law} | ours ({row.iloc[0]['params']}) | "
                                      + _stopped_cells(row.iloc[0]) + " |")
                labels.append(None)
            else:
                r = row.iloc[0]
                labels.append((law, f"ours ({r['params']})"))
                numbers.append([r[c] for c in TABLE4_COLUMNS])
                if law in TABLE4:
                    ratios.append((len(labels) - 1, ratio_of[(pset, law)]))
        shown = iter(fmt_columns(numbers))
        ratio_text = dict(ratios)
        for i, lab in enumerate(labels):
            if lab is None:
                lines.append(texts[i])
                continue
            lines.append(f"| {lab[0]} | {lab[1]} | " + " | ".join(next(shown)) + " |")
            if i in ratio_text:
                lines.append(f"| {lab[0]} | ours/paper | " + " | ".join(ratio_text[i]) + " |")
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
        done = branch[branch["status"] == "completed"]
        shown = iter(fmt_columns([[r[c] for c in TABLE4_COLUMNS] for _, r in done.iterrows()]))
        for _, r in branch.iterrows():
            vals = (" | ".join(next(shown)) if r["status"] == "completed"
                    else _stopped_cells(r))
            lines.append(f"| {r['law']} | {r['params']} | {vals} |")
        lines.append("")
    return "\n".join(lines)


def write_tables(metrics_files: list[str | Path], csv_path: str | Path, md_path: str | Path,
                 runs: dict | None = None) -> pd.DataFrame:
    df = table4_frame(metrics_files, runs)
    atomic_write_text(csv_path, df.to_csv(index=False))
    atomic_write_text(md_path, table4_markdown(df))
    return df
