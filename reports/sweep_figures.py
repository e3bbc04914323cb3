"""The sweep figures, from the Table 4 frame (table4.csv): RMSE against the uncertainty
scale, settling time against the initial error, and the beta sensitivity. Same style and
output as reports/figures.py (png + svg, written atomically; the paths are returned)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

import controllers  # controllers.LAWS: the registry, read at each figure
from reports.figures import COLORS, MARKERS, legend_below, plt, save, style
from reports.tables import in_study, joint_indices


def _joint_rmse_norm(df: pd.DataFrame) -> pd.Series:
    cols = [f"rmse_e{i}" for i in joint_indices(df)]
    return np.sqrt((df[cols] ** 2).sum(axis=1))


NOT_COMPLETED = "no completed run: see Failed runs"


def _message(stem, title: str, text: str) -> list[Path]:
    """A figure that says why it has nothing to plot (the file still appears: the workflow
    and the report expect it), instead of empty axes."""
    fig, ax = plt.subplots(figsize=(7, 1.4))
    ax.axis("off")
    ax.text(0.5, 0.5, text, ha="center", va="center", fontsize=10)
    fig.suptitle(title)
    return save(fig, stem)


def _nothing_to_plot(table: pd.DataFrame, studies: tuple[str, ...], stem, title: str,
                     completed: pd.DataFrame | None = None) -> list[Path] | None:
    """The message figure when none of `studies` ran ('Not run') or none of their runs
    completed (`completed`: the completed runs the figure would draw, default those of
    the studies); None when there is something to plot."""
    # a table without the studies column (runs given directly): all its runs count
    ran = (pd.concat([in_study(table, s) for s in studies]) if "studies" in table
           else table)
    if ran.empty:
        return _message(stem, title, f"Not run (the config has no `{studies[0]}` study)")
    if completed is None:
        completed = ran[ran["status"] == "completed"]
    if completed.empty:
        return _message(stem, title, NOT_COMPLETED)
    return None


def rmse_vs_scale(table: pd.DataFrame, stem) -> list[Path]:
    """RMSE (joint-error norm and tool-point norm) against the uncertainty scale s."""
    from reports.case_labels import metrics_window_text

    d = in_study(table, "uncertainty")
    d = d[d["status"] == "completed"].copy()
    # the window the study's metrics used (a short run's is not Table 4's)
    title = (f"RMSE over {metrics_window_text(d)} against the model uncertainty "
             "(paper gains)")
    said = _nothing_to_plot(table, ("uncertainty",), stem, title)
    if said is not None:
        return said
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), layout="constrained")
    for law in controllers.LAWS:
        r = d[d["law"] == law].sort_values("scale")
        if r.empty:
            continue
        kw = style(law, marker=MARKERS[law], label=law)
        axes[0].plot(r["scale"], _joint_rmse_norm(r), **kw)
        cart = np.sqrt(r["rmse_ex"] ** 2 + r["rmse_ey"] ** 2 + r["rmse_ez"] ** 2)
        axes[1].plot(r["scale"], cart, **kw)
    for ax, lab in zip(axes, ("‖RMSE(e_1..e_n)‖ (rad)", "‖RMSE(e_x, e_y, e_z)‖ (m)"),
                       strict=True):
        ax.set_yscale("log")
        ax.set_xlabel("uncertainty scale s (nominal model = (1 − s) × true)")
        ax.set_ylabel(lab)
    fig.suptitle(title)
    legend_below(fig, axes[0])
    return save(fig, stem)


def settle_vs_initial_error(table: pd.DataFrame, stem) -> list[Path]:
    """Max over joints of the settling time (|e| <= 1e-3 rad) against ||e1(0)|| (the table's
    initial_error_norm, read from each recording).

    Runs that never settle have no settling time: they are drawn in a strip of their own
    above the time axis, one labelled row per law and set. The dashed line is Eq. 23's
    sliding-phase bound of the FxNTSMC runs' recorded gains (sliding_bound_s; the reaching
    phase has no constant bound, Eq. 35), one line per distinct value.
    """
    settle_cols = [c for c in table.columns if c.startswith("settle_s_")]
    title = "Settling time (|e_i| ≤ 1e-3 rad for good) against the initial error"
    # no settling columns: no run of the table has metrics
    done = table[table["status"] == "completed"] if settle_cols else table.iloc[0:0]
    said = _nothing_to_plot(table, ("initial_condition", "initial_condition_equal_gain"),
                            stem, title, completed=done)
    if said is not None:
        return said
    set_col = "param_set" if "param_set" in table else "params"
    series = []
    for law in controllers.LAWS:
        for pset, ls in (("paper", None), ("equal-gain", ":")):
            r = table[(table["law"] == law) & (table[set_col] == pset)
                      & table["initial_error_norm"].notna()]
            if r.empty:
                continue
            xs = r["initial_error_norm"].to_numpy(dtype=float)
            vals = r[settle_cols].to_numpy(dtype=float)
            never = np.isnan(vals).any(axis=1) | (r["status"] != "completed").to_numpy()
            ys = np.nanmax(np.where(never[:, None], 0.0, vals), axis=1)
            series.append((law, pset, ls, xs, ys, never))
    rows = [f"{law} ({pset})" for law, pset, _, _, _, never in series if never.any()]
    fig, (top, ax) = plt.subplots(
        2, 1, figsize=(7.5, 4.6 + 0.22 * len(rows)), sharex=True, layout="constrained",
        gridspec_kw={"height_ratios": [0.6 + 0.35 * max(len(rows), 1), 4]})
    for law, pset, ls, xs, ys, never in series:
        label = f"{law} ({pset})"
        filled = pset == "paper"
        kw = style(law, ls=ls or style(law)["ls"])
        order = np.argsort(xs)
        ok = ~never[order]
        ax.plot(xs[order][ok], ys[order][ok], lw=1.0, **kw)
        ax.scatter(xs[~never], ys[~never], marker=MARKERS[law], label=label,
                   color=COLORS[law] if filled else "none", edgecolors=COLORS[law])
        if never.any():
            top.scatter(xs[never], np.full(never.sum(), rows.index(label)),
                        marker=MARKERS[law], color=COLORS[law] if filled else "none",
                        edgecolors=COLORS[law])
    top.set_yticks(range(len(rows)), rows, fontsize=7)
    top.set_ylim(-0.7, max(len(rows), 1) - 0.3)
    top.invert_yaxis()
    top.set_title("never settled within the run" if rows else
                  "never settled within the run: none", fontsize=8, loc="left")
    top.grid(axis="y", visible=False)
    bounds = sorted(set(table.loc[table["law"] == "FxNTSMC", "sliding_bound_s"].dropna()))
    for b in bounds:
        ax.axhline(b, color="k", ls="--", lw=1)
        ax.annotate(f"Eq. 23 sliding-phase bound {b:.3g} s", (0.01, b),
                    xycoords=("axes fraction", "data"), va="bottom", fontsize=8)
    ax.set_ylim(bottom=0)
    ax.set_xlabel("initial joint error ‖e_1(0)‖ (rad)")
    ax.set_ylabel("settling time, max over joints (s)")
    fig.suptitle(title)
    legend_below(fig, ax, ncol=3)
    return save(fig, stem)


def beta_sensitivity(table: pd.DataFrame, stem) -> list[Path]:
    """FxNTSMC's joint RMSE and chattering for each beta of the `beta` study, per set."""
    d = pd.concat([in_study(table, "beta"), in_study(table, "paper_case")])
    d = d.drop_duplicates(subset=["law", "params", "ic", "scale"])
    d = d[(d["law"] == "FxNTSMC") & (d["status"] == "completed")].copy()
    title = "FxNTSMC: sensitivity to β"
    said = _nothing_to_plot(table, ("beta",), stem, title, completed=d)
    if said is not None:
        return said

    def beta_of(label: str) -> float:
        for part in label.split("-"):
            if part.startswith("beta"):
                return float(part[4:])
        return 2.5

    d["beta"] = d["params"].map(beta_of)
    d["set"] = d["params"].map(lambda s: "equal-gain" if s.startswith("equal-gain") else "paper")
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), layout="constrained")
    for pset, marker in (("paper", "o"), ("equal-gain", "s")):
        r = d[d["set"] == pset].sort_values("beta")
        if r.empty:
            continue
        kw = {"marker": marker, "label": pset, "color": COLORS["FxNTSMC"],
              "ls": "-" if pset == "paper" else ":"}
        axes[0].plot(r["beta"], _joint_rmse_norm(r), **kw)
        chat = r[[c for c in r.columns if c.startswith("chattering_")]].sum(axis=1)
        axes[1].plot(r["beta"], chat, **kw)
    axes[0].set_yscale("log")
    axes[0].set_ylabel("‖RMSE(e_1..e_n)‖ (rad)")
    axes[1].set_yscale("log")
    axes[1].set_ylabel("chattering, sum over joints (N m/s)")
    for ax in axes:
        ax.set_xlabel("β (the paper gives only β > 2)")
    fig.suptitle(title)
    legend_below(fig, axes[0])
    return save(fig, stem)
