"""The Monte Carlo study's figures, from monte_carlo.csv's frame (one parameter set each):

    distributions(df, pset, stem)            worst-joint RMSE and settling time per law
    rmse_vs_parameter(df, pset, stem)        RMSE against the most influential drawn value
    success_vs_perturbation(df, pset, stem)  success rate against the perturbation size

Same style and output as reports/figures.py (png + svg, atomic; legends below, the set in
the title). A run without a value (diverged; a joint that never settled) is not dropped:
it is drawn in a labelled strip of its own above the axis, as the sweep figures do.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from reports.figures import (
    COLORS,
    MARKERS,
    SET_TITLES,
    group_title,
    legend_below,
    plt,
    save,
)
from reports.monte_carlo import FIGURE_NAMES, SUCCESS_RULE, wilson
from reports.tables import LAW_ORDER

NAMES = FIGURE_NAMES
MAX_POINTS = 500  # above this many runs per law a box shows no points; scatters are raster


def _laws(df: pd.DataFrame) -> list[str]:
    return sorted(df["law"].unique(), key=lambda law: (LAW_ORDER.get(law, 99), law))


def _title(fig, text: str, pset: str, d: pd.DataFrame | None = None) -> None:
    """The set in the title, with the label of each law of `d` whose gains change it."""
    labels = {} if d is None else dict(zip(d["law"], d["params"], strict=True))
    fig.suptitle(f"{text} — {group_title(SET_TITLES.get(pset, pset), pset, labels)}")


def _of_set(df: pd.DataFrame, pset: str) -> pd.DataFrame:
    """The rows of one named set (param_set; a table without it: params)."""
    return df[df["param_set" if "param_set" in df else "params"] == pset]


def _ranks(v: np.ndarray) -> np.ndarray:
    return pd.Series(v).rank(method="average").to_numpy()


def spearman(x, y) -> float:
    """Spearman's rank correlation (ties: average ranks; +inf ranks above every finite
    value); NaN when either side is constant or there are fewer than three pairs."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    keep = ~(np.isnan(x) | np.isnan(y))
    x, y = x[keep], y[keep]
    if x.size < 3:
        return math.nan
    rx, ry = _ranks(x), _ranks(y)
    if np.ptp(rx) == 0 or np.ptp(ry) == 0:
        return math.nan
    return float(np.corrcoef(rx, ry)[0, 1])


def most_influential(g: pd.DataFrame) -> tuple[str | None, float]:
    """The drawn value whose |Spearman correlation| with the worst-joint RMSE (a run
    without one as +inf) is largest, and that correlation; (None, NaN) if none has one.
    Ties go to the name first in the table's column order."""
    y = g["rmse_joint_max"].to_numpy(dtype=float)
    y = np.where(np.isnan(y), np.inf, y)
    best, rho = None, math.nan
    for col in [c for c in g.columns if c.startswith("drawn_")]:
        r = spearman(g[col].to_numpy(dtype=float), y)
        if not math.isnan(r) and (best is None or abs(r) > abs(rho)):
            best, rho = col[len("drawn_"):], r
    return best, rho


def _strip(ax, rows: list[str], title: str) -> None:
    ax.set_yticks(range(len(rows)), rows, fontsize=7)
    ax.set_ylim(-0.7, max(len(rows), 1) - 0.3)
    ax.invert_yaxis()
    ax.grid(axis="y", visible=False)
    ax.set_title(title, fontsize=8, loc="left")


def _jitter(n: int, k: int) -> np.ndarray:
    """Deterministic horizontal offsets for n points at category k."""
    return k + (np.arange(n) - (n - 1) / 2) * (0.5 / max(n, 1))


def distributions(df: pd.DataFrame, pset: str, stem) -> list[Path]:
    """Box plots (5-95 % whiskers, every run as a point up to MAX_POINTS runs) of the
    worst-joint RMSE and of the slowest joint's settling time per law, log scale; the runs
    without a value in strips above: diverged (both panels), never settled (settling)."""
    d = _of_set(df, pset)
    laws = _laws(d)
    fig, axes = plt.subplots(2, 2, figsize=(10, 5.2), layout="constrained",
                             gridspec_kw={"height_ratios": [1, 4]}, sharex="col")
    panels = (("rmse_joint_max", "worst-joint RMSE over the window (rad)"),
              ("settle_s_max", "settling time, slowest joint (s)"))
    for j, (col, ylabel) in enumerate(panels):
        top, ax = axes[0, j], axes[1, j]
        rows = ["diverged"] + (["never settled"] if col == "settle_s_max" else [])
        for k, law in enumerate(laws):
            g = d[d["law"] == law]
            v = g[col].to_numpy(dtype=float)
            ok = ~np.isnan(v)
            color = COLORS.get(law, "k")
            if ok.any():
                ax.boxplot(v[ok], positions=[k], widths=0.5, whis=(5, 95), showfliers=False,
                           medianprops={"color": color, "lw": 2})
                pts = v[ok] if ok.sum() <= MAX_POINTS else v[ok][:0]
                ax.scatter(_jitter(pts.size, k), pts, s=9, color=color, alpha=0.6,
                           marker=MARKERS.get(law, "o"), label=law, zorder=3)
            div = (g["status"] != "completed").to_numpy()
            for r, mask in enumerate([div, ~ok & ~div][:len(rows)]):
                if mask.any():
                    top.scatter(_jitter(int(mask.sum()), k), np.full(mask.sum(), r), s=9,
                                color=color, marker=MARKERS.get(law, "o"),
                                rasterized=bool(mask.sum() > MAX_POINTS))
                    top.annotate(f"{int(mask.sum())} of {len(g)}", (k + 0.3, r),
                                 fontsize=7, va="center")
        _strip(top, rows, "runs without a value")
        if (~np.isnan(d[col].to_numpy(dtype=float))).any():
            ax.set_yscale("log")
        ax.set_ylabel(ylabel)
        ax.set_xticks(range(len(laws)), laws)
        ax.set_xlim(-0.6, len(laws) - 0.4)
    _title(fig, f"Monte Carlo: tracking over {d['sample'].nunique()} sampled robots", pset, d)
    legend_below(fig, axes[1, 0])
    return save(fig, stem)


def rmse_vs_parameter(df: pd.DataFrame, pset: str, stem) -> list[Path]:
    """Per law, the worst-joint RMSE against its most influential drawn value (named with
    its Spearman ρ in the panel's title); diverged runs in a strip above."""
    d = _of_set(df, pset)
    laws = _laws(d)
    fig, axes = plt.subplots(2, max(len(laws), 1), figsize=(4.2 * max(len(laws), 1), 4.4),
                             layout="constrained", gridspec_kw={"height_ratios": [1, 4]},
                             squeeze=False)
    for k, law in enumerate(laws):
        g = d[d["law"] == law]
        top, ax = axes[0, k], axes[1, k]
        name, rho = most_influential(g)
        color, marker = COLORS.get(law, "k"), MARKERS.get(law, "o")
        if name is None:
            ax.set_title(f"{law}: no drawn value varies with the RMSE", fontsize=9)
            _strip(top, ["diverged"], "runs without a value")
            continue
        x = g[f"drawn_{name}"].to_numpy(dtype=float)
        y = g["rmse_joint_max"].to_numpy(dtype=float)
        ok = ~np.isnan(y)
        ax.scatter(x[ok], y[ok], s=12, color=color, marker=marker, label=law,
                   rasterized=len(g) > MAX_POINTS)
        if ok.any():
            ax.set_yscale("log")
        top.scatter(x[~ok], np.zeros((~ok).sum()), s=12, color=color, marker=marker)
        _strip(top, ["diverged"], f"runs without a value: {int((~ok).sum())} of {len(g)}")
        top.sharex(ax)
        ax.set_title(f"{law}: {name} (Spearman ρ = {rho:.2f})", fontsize=9)
        ax.set_xlabel(f"drawn {name}")
        ax.set_ylabel("worst-joint RMSE (rad)")
    _title(fig, "Monte Carlo: RMSE against the most influential drawn parameter "
           "(largest |Spearman ρ| with the worst-joint RMSE)", pset, d)
    handles = [h for ax in axes[1] for h in ax.get_legend_handles_labels()[0]]
    if handles:
        fig.legend(handles, [h.get_label() for h in handles], loc="outside lower center",
                   ncol=len(handles), frameon=False)
    return save(fig, stem)


def perturbation_bins(sizes, n_bins: int | None = None) -> np.ndarray:
    """Bin edges over the perturbation sizes: equal counts (quantiles of all the samples,
    so every law shares the bins), at most 6 bins and at least 5 samples per bin."""
    s = np.sort(np.asarray(sizes, dtype=float))
    s = s[np.isfinite(s)]
    if s.size == 0:
        return np.array([0.0, 1.0])
    n_bins = n_bins or max(1, min(6, s.size // 5))
    edges = np.unique(np.quantile(s, np.linspace(0.0, 1.0, n_bins + 1)))
    if edges.size < 2:
        edges = np.array([s[0] - 0.5, s[0] + 0.5]) if s[0] == 0 else s[0] * np.array(
            [0.9, 1.1])
    return edges


def binned_success(g: pd.DataFrame, edges: np.ndarray) -> list[tuple]:
    """Per bin with samples: (mean size, rate, Wilson low, Wilson high, n)."""
    x = g["perturbation_size"].to_numpy(dtype=float)
    ok = g["success"].astype(bool).to_numpy()
    idx = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, edges.size - 2)
    out = []
    for b in range(edges.size - 1):
        m = idx == b
        if m.any():
            k, n = int(ok[m].sum()), int(m.sum())
            lo, hi = wilson(k, n)
            out.append((float(x[m].mean()), k / n, lo, hi, n))
    return out


def success_vs_perturbation(df: pd.DataFrame, pset: str, stem) -> list[Path]:
    """Success rate (SUCCESS_RULE) per bin of perturbation size, Wilson 95 % intervals."""
    d = _of_set(df, pset)
    laws = _laws(d)
    edges = perturbation_bins(d["perturbation_size"])
    fig, ax = plt.subplots(figsize=(7.5, 4.2), layout="constrained")
    width = float(edges[-1] - edges[0]) or 1.0
    for k, law in enumerate(laws):
        pts = binned_success(d[d["law"] == law], edges)
        if not pts:
            continue
        x = np.array([p[0] for p in pts]) + (k - (len(laws) - 1) / 2) * 0.012 * width
        rate = np.array([p[1] for p in pts])
        err = np.clip([[p[1] - p[2] for p in pts], [p[3] - p[1] for p in pts]], 0.0, None)
        ax.errorbar(x, rate, yerr=err, color=COLORS.get(law, "k"), marker=MARKERS.get(law, "o"),
                    capsize=3, lw=1, label=law)
    for e in edges:
        ax.axvline(e, color="#bbb", lw=0.6, zorder=0)
    ax.set_ylim(-0.05, 1.05)
    ax.set_xlabel("perturbation size of the sampled robot (bins of equal count: grey lines)")
    ax.set_ylabel("success rate (Wilson 95 % interval)")
    ax.set_title(SUCCESS_RULE, fontsize=7, loc="left", wrap=True)
    _title(fig, "Monte Carlo: success rate against the perturbation size", pset, d)
    legend_below(fig, ax)
    return save(fig, stem)


def all_figures(df: pd.DataFrame, pset: str, outdir: str | Path) -> list[Path]:
    """The three figures of one set: <outdir>/<name>_<pset>.png and .svg."""
    out = Path(outdir)
    return [*distributions(df, pset, out / f"distributions_{pset}"),
            *rmse_vs_parameter(df, pset, out / f"rmse_vs_parameter_{pset}"),
            *success_vs_perturbation(df, pset, out / f"success_vs_perturbation_{pset}")]
