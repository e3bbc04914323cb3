"""The Monte Carlo study's tables, from its per-sample JSON files.

    samples_frame(paths) -> DataFrame      results/tables/monte_carlo.csv, one row per sample
    summary_frame(samples) -> DataFrame    results/tables/monte_carlo_summary.csv (+ .md)

A sample file (`results/monte_carlo/<law>/<params>/sample<i:05d>.json`) holds law, params
(the label: the set with the law's overrides, e.g. paper-K26, as its folder), param_set (the
named set; a file without it is of the set `params`), sample, seed, uncertainty_scale, drawn
(name -> value), perturbation_size and metrics (the `fxsmc metrics` dict). monte_carlo.csv:
those fields (param_set after perturbation_size), `drawn_<name>` per drawn value, the
metrics flattened as in table4.csv (per-joint lists as `<key>_<i>`), and three derived
columns: rmse_joint_max, settle_s_max and success (SUCCESS_RULE). Rows are sorted by law,
params, sample, the columns by a fixed rule: the same files give the same bytes.

Summary statistics (per law and set): the success rate with its Wilson 95 % interval; of
each metric in METRICS the median, the 5-95 % range and a bootstrap 95 % interval of the
median (BOOT_RESAMPLES resamples, a generator seeded from BOOT_SEED and the law and set,
so a group's interval does not depend on which other groups exist). For the tracking
metrics (RMSE, settling time) a run without a value (diverged, or a joint that never
settled) counts as +inf, worse than every run with one: the median is then that of all
runs, not of the good ones. The other metrics are taken over the completed runs.
"""

from __future__ import annotations

import json
import math
import re
import zlib
from pathlib import Path

import numpy as np
import pandas as pd

from filerules import atomic_write_text
from reports.tables import fmt_number, joint_indices

SUCCESS_RULE = ("success: the run completed and every joint settled, |e_i| ≤ 1e-3 rad from "
                "some time to the end of the run (the metrics' settle_s, not null)")
BOOT_RESAMPLES = 2000
BOOT_SEED = 20140  # any fixed number: the intervals are reproducible, not tuned
_BLOCK_VALUES = 2_000_000  # values drawn at once by the bootstrap (16 MB)
Z95 = 1.959963984540054  # the standard normal's 97.5 % quantile

# (column of monte_carlo.csv, label, unit, a missing value counts as +inf)
METRICS = (("rmse_joint_max", "worst-joint RMSE", "rad", True),
           ("rmse_tool", "tool-point RMSE ‖(e_x, e_y, e_z)‖", "m", True),
           ("settle_s_max", "settling time, slowest joint", "s", True),
           ("peak_tau_max", "peak |τ|, largest joint", "N m", False),
           ("chattering_sum", "chattering, sum over joints", "N m/s", False),
           ("observer_rmse_max", "observer RMSE, worst joint", "rad/s²", False))

# the figures of each parameter set: results/figures/monte_carlo/<name>_<set>.png and .svg
FIGURE_NAMES = ("distributions", "rmse_vs_parameter", "success_vs_perturbation")

_FIELDS = ("law", "params", "sample", "seed", "uncertainty_scale", "perturbation_size",
           "drawn", "metrics")
_SKIP = {"law", "params", "ic", "scale", "status", "reason"}  # metrics keys shown elsewhere
_METRIC_ORDER = ("rmse_ex", "rmse_ey", "rmse_ez")
_LIST_ORDER = ("settle_s", "peak_tau", "chattering", "observer_rmse", "initial_error",
               "window_s")


class MonteCarloError(ValueError):
    """A sample file that is not what the study's jobs write (the message names it)."""


def _natural(name: str) -> tuple:
    return tuple(int(p) if p.isdigit() else p for p in re.split(r"(\d+)", name))


def _number(v, what: str) -> float:
    if v is None:
        return math.nan
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise MonteCarloError(f"{what} is {v!r}, not a number")
    return float(v)


def read_sample(path: str | Path) -> dict:
    """One sample file as a flat row (the columns of monte_carlo.csv, derived ones aside)."""
    path = Path(path)
    try:
        s = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise MonteCarloError(f"{path}: not a readable JSON file ({exc})") from None
    if not isinstance(s, dict):
        raise MonteCarloError(f"{path}: holds {type(s).__name__}, not an object")
    missing = [k for k in _FIELDS if k not in s]
    if missing:
        raise MonteCarloError(f"{path}: missing key {missing[0]!r}")
    if not isinstance(s["drawn"], dict) or not isinstance(s["metrics"], dict):
        bad = "drawn" if not isinstance(s["drawn"], dict) else "metrics"
        raise MonteCarloError(f"{path}: {bad!r} is not an object")
    if isinstance(s["sample"], bool) or not isinstance(s["sample"], int):
        raise MonteCarloError(f"{path}: 'sample' is {s['sample']!r}, not an integer")
    row = {"law": str(s["law"]), "params": str(s["params"]), "sample": s["sample"],
           "seed": s["seed"],
           "uncertainty_scale": _number(s["uncertainty_scale"], f"{path}: 'uncertainty_scale'"),
           "perturbation_size": _number(s["perturbation_size"], f"{path}: 'perturbation_size'"),
           "param_set": str(s.get("param_set", s["params"]))}
    for name in sorted(s["drawn"], key=_natural):
        row[f"drawn_{name}"] = _number(s["drawn"][name], f"{path}: drawn {name!r}")
    m = s["metrics"]
    if m.get("status") not in ("completed", "diverged"):
        raise MonteCarloError(f"{path}: metrics 'status' is {m.get('status')!r}, not "
                              f"'completed' or 'diverged'")
    row["status"] = m["status"]
    row["reason"] = str(m.get("reason") or "")
    for key in sorted((k for k in m if k not in _SKIP), key=_metric_rank):
        v = m[key]
        if isinstance(v, list):
            for i, x in enumerate(v):
                row[f"{key}_{i + 1}"] = _number(x, f"{path}: metrics {key!r}[{i}]")
        elif v is None and key in _LIST_ORDER:
            continue  # a per-joint value without data (diverged, no observer)
        elif v is None or isinstance(v, int | float) and not isinstance(v, bool):
            row[key] = _number(v, f"{path}: metrics {key!r}")
    return row


def _metric_rank(key: str) -> tuple:
    if key in _METRIC_ORDER:
        return (0, _METRIC_ORDER.index(key), 0)
    if key.startswith("rmse_e") and key[6:].isdigit():
        return (1, int(key[6:]), 0)
    if key in _LIST_ORDER:
        return (2, _LIST_ORDER.index(key), 0)
    return (3, 0, key)


def _column_rank(col: str, first: list[str]) -> tuple:
    """Fixed column order: the key fields, drawn_* by name, status, reason, the metrics."""
    if col in first:
        return (0, first.index(col))
    if col.startswith("drawn_"):
        return (1, _natural(col))
    if col in ("status", "reason"):
        return (2, ("status", "reason").index(col))
    for j, key in enumerate(_LIST_ORDER):
        if col.startswith(f"{key}_") and col[len(key) + 1:].isdigit():
            return (4, j, int(col[len(key) + 1:]))
    if col.startswith("rmse_e") and col[6:].isdigit():
        return (3, 3 + int(col[6:]))
    if col in _METRIC_ORDER:
        return (3, _METRIC_ORDER.index(col))
    return (5, col)


def samples_frame(paths) -> pd.DataFrame:
    """monte_carlo.csv's frame from the sample files (any order)."""
    rows = [read_sample(p) for p in paths]
    first = ["law", "params", "sample", "seed", "uncertainty_scale", "perturbation_size",
             "param_set"]
    df = pd.DataFrame(rows, columns=first if not rows else None)
    if df.empty:
        return add_derived(df.assign(status=pd.Series(dtype=str), reason=pd.Series(dtype=str)))
    dup = df.duplicated(subset=["law", "params", "sample"], keep=False)
    if dup.any():
        r = df[dup].iloc[0]
        raise MonteCarloError(f"sample {r['sample']} of {r['law']}/{r['params']} is given by "
                              f"more than one file")
    # a key null in every file that has it, given per joint by others: the per-joint columns
    empty = [c for c in df.columns if f"{c}_1" in df.columns and df[c].isna().all()]
    df = df.drop(columns=empty)
    df = df[sorted(df.columns, key=lambda c: _column_rank(c, first))]
    df = df.sort_values(["law", "params", "sample"], kind="stable").reset_index(drop=True)
    return add_derived(df)


def add_derived(df: pd.DataFrame) -> pd.DataFrame:
    """rmse_joint_max, rmse_tool, settle_s_max, peak_tau_max, chattering_sum,
    observer_rmse_max and success (NaN where a run has no value)."""
    df = df.copy()
    done = (df["status"] == "completed").to_numpy()

    def cols(prefix):
        return [f"{prefix}{i}" for i in joint_indices(df, prefix)]

    def reduce(prefix, how, need_all=True):
        c = cols(prefix)
        if not c:
            return np.full(len(df), np.nan)
        a = df[c].to_numpy(dtype=float)
        out = getattr(np, how)(np.where(np.isnan(a), 0.0, a), axis=1)
        bad = np.isnan(a).any(axis=1) if need_all else np.isnan(a).all(axis=1)
        return np.where(bad | ~done, np.nan, out)

    df["rmse_joint_max"] = reduce("rmse_e", "max")
    tool = [c for c in ("rmse_ex", "rmse_ey", "rmse_ez") if c in df]
    t = df[tool].to_numpy(dtype=float) if tool else np.full((len(df), 1), np.nan)
    df["rmse_tool"] = np.where(done, np.sqrt(np.sum(t**2, axis=1)), np.nan)
    df["settle_s_max"] = reduce("settle_s_", "max")
    df["peak_tau_max"] = reduce("peak_tau_", "max")
    df["chattering_sum"] = reduce("chattering_", "sum")
    df["observer_rmse_max"] = reduce("observer_rmse_", "max")
    df["success"] = done & np.isfinite(df["settle_s_max"].to_numpy(dtype=float))
    return df


def read_samples_table(csv_path: str | Path) -> pd.DataFrame:
    """monte_carlo.csv read back (pandas' default parser gives every float back exactly
    as written: tests/test_monte_carlo_tables.py checks it)."""
    return pd.read_csv(csv_path)


def write_samples_table(paths, csv_path: str | Path) -> pd.DataFrame:
    df = samples_frame(paths)
    atomic_write_text(csv_path, df.to_csv(index=False))
    return df


# -- statistics -------------------------------------------------------------------------
def quantile(values, q: float) -> float:
    """The q-quantile with linear interpolation between order statistics (numpy's default)
    that keeps +inf: between a finite value and +inf, or two +inf, it is +inf."""
    s = np.sort(np.asarray(values, dtype=float))
    if s.size == 0:
        return math.nan
    pos = q * (s.size - 1)
    lo, hi = math.floor(pos), math.ceil(pos)
    frac = pos - lo
    if frac == 0.0 or s[lo] == s[hi]:
        return float(s[lo])
    if math.isinf(s[hi]):
        return math.inf
    return float(s[lo] + frac * (s[hi] - s[lo]))


def group_rng(law: str, params: str) -> np.random.Generator:
    """The bootstrap's generator of one law and set: seeded from BOOT_SEED and the names."""
    tag = zlib.crc32(f"{law}/{params}".encode())
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence([BOOT_SEED, tag])))


def bootstrap_median_ci(values, rng: np.random.Generator, resamples: int = BOOT_RESAMPLES,
                        level: float = 0.95) -> tuple[float, float]:
    """Percentile bootstrap interval of the median (NaN, NaN for no values)."""
    v = np.asarray(values, dtype=float)
    if v.size == 0:
        return math.nan, math.nan
    block = max(1, _BLOCK_VALUES // v.size)  # resamples per block: bounded memory
    meds = np.concatenate([np.median(v[rng.integers(0, v.size, size=(min(block, resamples - i),
                                                                     v.size))], axis=1)
                           for i in range(0, resamples, block)])
    a = (1.0 - level) / 2
    return quantile(meds, a), quantile(meds, 1.0 - a)


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a proportion k/n (NaN, NaN for n = 0)."""
    if n == 0:
        return math.nan, math.nan
    p = k / n
    den = 1.0 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    # at k = 0 (k = n) the end is 0 (1) exactly; rounding would leave it a hair off
    return (0.0 if k == 0 else max(0.0, mid - half)), (1.0 if k == n else min(1.0, mid + half))


def metric_values(g: pd.DataFrame, col: str, missing_is_inf: bool) -> np.ndarray:
    """A group's values of one metric: a missing value as +inf, or left out."""
    v = g[col].to_numpy(dtype=float) if col in g else np.full(len(g), np.nan)
    if missing_is_inf:
        return np.where(np.isnan(v), np.inf, v)
    return v[(g["status"] == "completed").to_numpy() & ~np.isnan(v)]


def summary_frame(samples: pd.DataFrame, resamples: int = BOOT_RESAMPLES) -> pd.DataFrame:
    """One row per law and set (params: its label; param_set: the named set): n, n_completed,
    n_success, success_rate, success_lo/hi (Wilson 95 %), and per metric <m>_n, <m>_median,
    <m>_p05, <m>_p95, <m>_ci_lo, <m>_ci_hi."""
    rows = []
    for (law, params), g in samples.groupby(["law", "params"], sort=True):
        n, k = len(g), int(g["success"].astype(bool).sum())
        lo, hi = wilson(k, n)
        sets = g["param_set"] if "param_set" in g else pd.Series([params])
        row = {"law": law, "params": params, "param_set": str(sets.iloc[0]), "n": n,
               "n_completed": int((g["status"] == "completed").sum()), "n_success": k,
               "success_rate": k / n, "success_lo": lo, "success_hi": hi}
        rng = group_rng(law, params)
        for col, _label, _unit, inf in METRICS:
            v = metric_values(g, col, inf)
            ci = bootstrap_median_ci(v, rng, resamples)
            row.update({f"{col}_n": int(v.size), f"{col}_median": quantile(v, 0.5),
                        f"{col}_p05": quantile(v, 0.05), f"{col}_p95": quantile(v, 0.95),
                        f"{col}_ci_lo": ci[0], f"{col}_ci_hi": ci[1]})
        rows.append(row)
    return pd.DataFrame(rows)


def summary_markdown(summary: pd.DataFrame) -> str:
    lines = ["# Monte Carlo study: summary per law and parameter set", "",
             f"Rule: {SUCCESS_RULE}; interval: Wilson 95 %.", "",
             "| law | set | n | completed | success | success rate | 95 % interval |",
             "|---|---|---|---|---|---|---|"]
    for _, r in summary.iterrows():
        lines.append(f"| {r['law']} | {r['params']} | {r['n']} | {r['n_completed']} | "
                     f"{r['n_success']} | {fmt_number(r['success_rate'])} | "
                     f"{fmt_number(r['success_lo'])} – {fmt_number(r['success_hi'])} |")
    lines.append("")
    for col, label, unit, inf in METRICS:
        how = ("a run without a value (diverged, never settled) counts as ∞" if inf else
               "over the completed runs")
        lines += [f"## {label} ({unit})", "", f"Median, its bootstrap 95 % interval "
                  f"({BOOT_RESAMPLES} resamples) and the 5–95 % range; {how}.", "",
                  "| law | set | n | median | 95 % CI of the median | 5–95 % range |",
                  "|---|---|---|---|---|---|"]
        for _, r in summary.iterrows():
            lines.append(f"| {r['law']} | {r['params']} | {r[f'{col}_n']} | "
                         f"{fmt_number(r[f'{col}_median'])} | "
                         f"{fmt_number(r[f'{col}_ci_lo'])} – {fmt_number(r[f'{col}_ci_hi'])} | "
                         f"{fmt_number(r[f'{col}_p05'])} – {fmt_number(r[f'{col}_p95'])} |")
        lines.append("")
    return "\n".join(lines)


def write_summary(samples_csv: str | Path, csv_path: str | Path, md_path: str | Path
                  ) -> pd.DataFrame:
    summary = summary_frame(read_samples_table(samples_csv))
    atomic_write_text(csv_path, summary.to_csv(index=False))
    atomic_write_text(md_path, summary_markdown(summary))
    return summary
