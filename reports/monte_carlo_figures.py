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
from matplotlib.lines import Line2D

from reports.figures import (
    COLORS,
    MARKERS,
    SET_TITLES,
    group_title,
    legend_below,
    plt,
    save,
)
from reports.monte_carlo import FIGURE_NAMES, SUCCESS_RULE, quantile, wilson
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


def _with_strip(ncols: int, strip: bool, figsize) -> tuple:
    """(figure, strip axes row or None, main axes row): the strip row only when some run
    has no value to draw (a strip that says nothing is left out)."""
    if strip:
        fig, axes = plt.subplots(2, ncols, figsize=figsize, layout="constrained",
                                 gridspec_kw={"height_ratios": [1, 4]}, squeeze=False)
        return fig, axes[0], axes[1]
    fig, axes = plt.subplots(1, ncols, figsize=(figsize[0], figsize[1] * 0.85),
                             layout="constrained", squeeze=False)
    return fig, None, axes[0]


def _jitter(n: int, k: int) -> np.ndarray:
    """Deterministic horizontal offsets for n points at category k."""
    return k + (np.arange(n) - (n - 1) / 2) * (0.5 / max(n, 1))


def _median_marker(ax, k: int, values: np.ndarray, color: str) -> None:
    """The median of all the runs as the summary table gives it (a run without a value as
    +inf, `reports.monte_carlo.quantile`): a black diamond, or at the top an arrow and "∞"
    when more than half of the runs have no value."""
    med = quantile(np.where(np.isnan(values), np.inf, values), 0.5)
    if math.isinf(med):
        ax.annotate("median ∞", (k, 0.97), xycoords=("data", "axes fraction"),
                    xytext=(k, 0.85), textcoords=("data", "axes fraction"), ha="center",
                    fontsize=7, arrowprops={"arrowstyle": "->", "color": color})
    elif math.isfinite(med):
        ax.scatter([k + 0.32], [med], marker="D", s=22, color="k", zorder=4)


def distributions(df: pd.DataFrame, pset: str, stem) -> list[Path]:
    """Box plots (5-95 % whiskers, every run as a point up to MAX_POINTS runs) of the
    worst-joint RMSE and of the slowest joint's settling time per law, log scale, of the
    runs with a value; beside each box a diamond at the median of all the runs as the
    summary table gives it (a run without a value as ∞: an arrow "median ∞" when that is
    ∞); the count of runs with a value under each law's name; the runs without a value in
    strips above (diverged; never settled), each strip only when it has a run."""
    d = _of_set(df, pset)
    laws = _laws(d)
    panels = (("rmse_joint_max", "worst-joint RMSE over the window (rad)"),
              ("settle_s_max", "settling time, slowest joint (s)"))
    div_all = (d["status"] != "completed").to_numpy()
    rows_of = {}
    for col, _ in panels:
        missing = np.isnan(d[col].to_numpy(dtype=float)) & ~div_all
        rows_of[col] = ((["diverged"] if div_all.any() else [])
                        + (["never settled"] if col == "settle_s_max" and missing.any()
                           else []))
    strip = any(rows_of.values())
    fig, tops, mains = _with_strip(2, strip, (10, 5.2))
    for j, (col, ylabel) in enumerate(panels):
        top, ax = (None if tops is None else tops[j]), mains[j]
        rows = rows_of[col]
        ticks = []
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
            _median_marker(ax, k, v, color)
            # three short lines: "30 of 30 with a value" on one ran into its neighbours
            ticks.append(f"{law}\n{int(ok.sum())} of {len(g)}\nwith a value")
            div = (g["status"] != "completed").to_numpy()
            masks = {"diverged": div, "never settled": ~ok & ~div}
            for r, name in enumerate(rows):
                mask = masks[name]
                if mask.any():
                    top.scatter(_jitter(int(mask.sum()), k), np.full(mask.sum(), r), s=9,
                                color=color, marker=MARKERS.get(law, "o"),
                                rasterized=bool(mask.sum() > MAX_POINTS))
                    top.annotate(f"{int(mask.sum())} of {len(g)} "
                                 f"({100 * mask.sum() / len(g):.0f} %)", (k, r + 0.28),
                                 fontsize=7, ha="center", va="top")
        if top is not None:
            if rows:
                _strip(top, rows, "runs without a value")
                top.set_xlim(-0.6, len(laws) - 0.4)
                top.set_xticks([])
            else:
                top.axis("off")
        if (~np.isnan(d[col].to_numpy(dtype=float))).any():
            ax.set_yscale("log")
        ax.set_ylabel(ylabel)
        ax.set_xticks(range(len(laws)), ticks, fontsize=8)
        ax.set_xlim(-0.6, len(laws) - 0.4)
    mains[0].set_title("boxes: runs with a value; ◆: all runs, diverged = ∞", fontsize=7.5,
                       loc="left")
    mains[1].set_title("boxes: runs that settled; ◆: all runs, never settled = ∞",
                       fontsize=7.5, loc="left")
    _title(fig, f"Monte Carlo: tracking over {d['sample'].nunique()} sampled robots", pset, d)
    # every law drawn, also one with no point in a panel (none settled: only its strip)
    handles = [Line2D([], [], marker=MARKERS.get(law, "o"), color=COLORS.get(law, "k"),
                      ls="none", ms=4, alpha=0.6) for law in laws]
    labels = list(laws)
    handles.append(Line2D([], [], marker="D", color="k", ls="none", ms=5))
    labels.append("median of all runs, as in the summary table (∞: more than half without "
                  "a value)")
    fig.legend(handles, labels, loc="outside lower center", ncol=len(handles), frameon=False,
               fontsize=8)
    return save(fig, stem)


LOG_SPAN = 10.0  # a y axis of RMSE is logarithmic only when its values span this factor


def use_log_axis(values) -> bool:
    """Whether positive values span at least `LOG_SPAN` (max / min): over a few per cent a
    log axis only hides the differences a linear one shows."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v) & (v > 0)]
    return bool(v.size) and float(v.max() / v.min()) >= LOG_SPAN


def rmse_vs_parameter(df: pd.DataFrame, pset: str, stem) -> list[Path]:
    """Per law, the worst-joint RMSE against its most influential drawn value (named with
    its Spearman ρ in the panel's title); a log y axis only over a decade or more
    (`use_log_axis`); diverged runs in a strip above, only when a run diverged."""
    d = _of_set(df, pset)
    laws = _laws(d)
    diverged = bool(np.isnan(d["rmse_joint_max"].to_numpy(dtype=float)).any())
    ncols = max(len(laws), 1)
    fig, tops, mains = _with_strip(ncols, diverged, (4.2 * ncols, 4.4))
    for k, law in enumerate(laws):
        g = d[d["law"] == law]
        top, ax = (None if tops is None else tops[k]), mains[k]
        name, rho = most_influential(g)
        color, marker = COLORS.get(law, "k"), MARKERS.get(law, "o")
        y = g["rmse_joint_max"].to_numpy(dtype=float)
        ok = ~np.isnan(y)
        if top is not None:
            _strip(top, ["diverged"], f"runs without a value: {int((~ok).sum())} of {len(g)}")
        if name is None:
            ax.set_title(f"{law}: no drawn value varies with the RMSE", fontsize=9)
            continue
        x = g[f"drawn_{name}"].to_numpy(dtype=float)
        ax.scatter(x[ok], y[ok], s=12, color=color, marker=marker, label=law,
                   rasterized=len(g) > MAX_POINTS)
        if use_log_axis(y[ok]):
            ax.set_yscale("log")
        if top is not None:
            top.scatter(x[~ok], np.zeros((~ok).sum()), s=12, color=color, marker=marker)
            top.sharex(ax)
        ax.set_title(f"{law}: {name} (Spearman ρ = {rho:.2f})", fontsize=9)
        ax.set_xlabel(f"drawn {name}")
        ax.set_ylabel("worst-joint RMSE (rad)")
    _title(fig, "Monte Carlo: RMSE against the most influential drawn parameter "
           "(largest |Spearman ρ| with the worst-joint RMSE)", pset, d)
    handles = [h for ax in mains for h in ax.get_legend_handles_labels()[0]]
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


SIZE_DEFINITION = ("perturbation size: the largest |u| of the sampled robot's relative "
                   "draws (mass, CoM, inertia, friction, external torque: value × (1 + u))")


def success_vs_perturbation(df: pd.DataFrame, pset: str, stem) -> list[Path]:
    """Success rate (SUCCESS_RULE) per bin of perturbation size (`SIZE_DEFINITION`): one
    point per law and bin at the bin's mean size, its Wilson 95 % interval and the bin's
    count n; no lines between the bins (a handful of samples per bin shows no trend)."""
    d = _of_set(df, pset)
    laws = _laws(d)
    # every law runs the same robots: bin the robots, not the runs (5 robots per bin, not
    # 5 runs that are the same robot under three laws)
    edges = perturbation_bins(d.drop_duplicates("sample")["perturbation_size"])
    fig, ax = plt.subplots(figsize=(7.5, 4.4), layout="constrained")
    width = float(edges[-1] - edges[0]) or 1.0
    for k, law in enumerate(laws):
        pts = binned_success(d[d["law"] == law], edges)
        if not pts:
            continue
        x = np.array([p[0] for p in pts]) + (k - (len(laws) - 1) / 2) * 0.02 * width
        rate = np.array([p[1] for p in pts])
        err = np.clip([[p[1] - p[2] for p in pts], [p[3] - p[1] for p in pts]], 0.0, None)
        ax.errorbar(x, rate, yerr=err, color=COLORS.get(law, "k"), marker=MARKERS.get(law, "o"),
                    capsize=3, lw=1, ls="none", label=law)
        if k == 0:
            for xi, p in zip(x, pts, strict=True):
                ax.annotate(f"n = {p[4]}", (xi, 1.07), ha="center", fontsize=7,
                            xycoords=("data", "data"))
    for e in edges:
        ax.axvline(e, color="#bbb", lw=0.6, zorder=0)
    ax.set_ylim(-0.05, 1.13)
    ax.set_xlabel(SIZE_DEFINITION + "; bins of equal count (grey lines), n: samples per "
                  "bin and law", fontsize=7.5)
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
