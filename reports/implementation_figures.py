"""The `implementation` study's figures, one per axis, from its frame
(`reports.implementation.implementation_frame`):

    axis_figure(df, "delay_steps", stem)  -> [<stem>.png, <stem>.svg]
    all_figures(df, outdir)               -> the files of every axis the frame has

Each figure: worst-joint RMSE (left) and the chattering index (right) against the axis, a
line per law and set (FxNTSMC's equal-gain set dotted, open markers), the effect growing to
the right on every axis (the encoder's N from none to coarse). An axis is logarithmic where
its values span a decade or more; a value a log axis cannot show (no noise, no encoder) sits
one step left of the others, labelled, behind a break mark. A run that did not complete has
no metrics: it is drawn as a cross at the top of both panels, at its value, in its law's
colour. Same style and output as reports/figures.py (png + svg, written atomically).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from reports.figures import COLORS, MARKERS, legend_below, plt, save, style
from reports.implementation import AXES, cases


def figure_stem(axis: str) -> str:
    """The file stem of an axis' figure (the workflow's rule names the same files)."""
    return f"implementation_{axis}"


def spans_decades(values) -> bool:
    """Whether the positive finite values span a factor 10 or more (a log axis then)."""
    v = np.asarray([x for x in values if np.isfinite(x) and x > 0], dtype=float)
    return v.size >= 2 and v.max() / v.min() >= 10.0 - 1e-9


def positions(axis: str, values) -> tuple[np.ndarray, dict]:
    """x positions of the axis' values and the axis settings {scale, ticks, labels,
    special (the position of the value a log axis cannot show, or None), invert}."""
    v = np.asarray(values, dtype=float)
    if axis == "step_s":
        x = 1e3 * v
        return x, {"scale": "log" if spans_decades(x) else "linear", "ticks": sorted(set(x)),
                   "labels": [f"{t:g}" for t in sorted(set(x))], "special": None}
    if axis == "encoder_counts":
        finite = v[np.isfinite(v)]
        top = (np.log2(finite.max()) + 4) if finite.size else 24.0
        x = np.where(np.isfinite(v), np.log2(np.where(np.isfinite(v), v, 1.0)), top)
        ticks = sorted(set(x), reverse=True)
        labels = ["none" if t == top else f"$2^{{{t:g}}}$" for t in ticks]
        return x, {"scale": "linear", "ticks": ticks, "labels": labels,
                   "special": top if not np.isfinite(v).all() else None, "invert": True}
    if axis == "noise" and spans_decades(v) or (axis == "noise" and (v == 0).any()):
        pos = v[v > 0]
        low = (pos.min() / 10.0) if pos.size else 1e-6
        x = np.where(v > 0, v, low)
        ticks = sorted(set(x))
        labels = ["0" if t == low and (v == 0).any() else f"{t:g}" for t in ticks]
        return x, {"scale": "log", "ticks": ticks, "labels": labels,
                   "special": low if (v == 0).any() else None}
    return v, {"scale": "log" if spans_decades(v) else "linear",
               "ticks": sorted(set(v)), "labels": [f"{t:g}" for t in sorted(set(v))],
               "special": None}


def _break_mark(ax, special: float, others: np.ndarray, log: bool) -> None:
    """Two slashes on the x axis between the special value and the first real one."""
    if not others.size:
        return
    first = others.min() if not ax.xaxis_inverted() else others.max()
    mid = math.sqrt(special * first) if log else 0.5 * (special + first)
    for dx in (-0.006, 0.006):
        ax.annotate("/", (mid, 0), xycoords=("data", "axes fraction"), ha="center",
                    va="center", fontsize=11, xytext=(dx * 400, 0), textcoords="offset points")


def axis_figure(df: pd.DataFrame, axis: str, stem, xlabel: str | None = None) -> list[Path]:
    """The figure of one axis (see the module docstring); `xlabel`: the x label with the
    study's values (reports.implementation.axis_labels), else AXES' without them."""
    d = df[df["axis"] == axis]
    title, label_without_values, _ = AXES[axis]
    xlabel = xlabel or label_without_values
    x_all, spec = positions(axis, d["value"].to_numpy(dtype=float))
    d = d.assign(_x=x_all)
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.9), layout="constrained")
    panels = (("rmse_worst", "worst-joint RMSE over Table 4's window (rad)"),
              ("chattering", "chattering index, Σ joints (N m/s)"))
    stopped = d[d["status"] != "completed"]
    for law, pset in cases(d):
        r = d[(d["law"] == law) & (d["param_set"] == pset)].sort_values("_x")
        ok = r[r["status"] == "completed"]
        equal = pset != "paper"
        kw = style(law, ls=":" if equal else style(law)["ls"])
        for ax, (col, _) in zip(axes, panels, strict=True):
            ax.plot(ok["_x"], ok[col], marker=MARKERS[law], label=f"{law} ({pset})",
                    mfc="none" if equal else COLORS[law], mec=COLORS[law], **kw)
    for ax, (col, label) in zip(axes, panels, strict=True):
        vals = d.loc[d["status"] == "completed", col].to_numpy(dtype=float)
        ax.set_yscale("log" if spans_decades(vals) else "linear")
        ax.set_xscale(spec["scale"])
        ax.set_xticks(spec["ticks"], spec["labels"])
        ax.minorticks_off()
        if spec.get("invert"):
            ax.invert_xaxis()
        if spec["special"] is not None:
            others = np.asarray([t for t in spec["ticks"] if t != spec["special"]])
            _break_mark(ax, spec["special"], others, spec["scale"] == "log")
        ax.set_xlabel(xlabel)
        ax.set_ylabel(label)
        for _, r in stopped.iterrows():
            ax.plot([r["_x"]], [0.97], transform=ax.get_xaxis_transform(), marker="x",
                    ms=9, mew=2, color=COLORS[r["law"]], ls="none", clip_on=False)
    if not stopped.empty:
        axes[0].plot([], [], marker="x", ms=9, mew=2, color="k", ls="none",
                     label="did not complete (cross at the top, law's colour)")
    n_stop = len(stopped)
    fig.suptitle(f"Beyond the paper: {title}, one effect at a time around the study's centre"
                 + (f" ({n_stop} run{'s' if n_stop != 1 else ''} did not complete)"
                    if n_stop else ""))
    legend_below(fig, axes[0], ncol=3)
    return save(fig, stem)


def all_figures(df: pd.DataFrame, outdir: str | Path, labels: dict[str, str] | None = None
                ) -> list[Path]:
    """One figure per axis the frame has, `<outdir>/implementation_<axis>.{png,svg}`;
    `labels`: axis -> x label (reports.implementation.axis_labels)."""
    out = []
    for axis in AXES:
        if not df.empty and (df["axis"] == axis).any():
            out += axis_figure(df, axis, Path(outdir) / figure_stem(axis),
                               (labels or {}).get(axis))
    return out
