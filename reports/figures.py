"""The paper's Figures 3-8 for the paper case, from the recordings; the shared style.

Every function takes already-read data (DataFrames from `cosim.recording.read_run`) and
writes `<stem>.png` and `<stem>.svg` atomically; it returns the paths. The sweep figures
(from the Table 4 frame) are in reports/sweep_figures.py, Figures 3 and 4 (the observer's
estimates with their errors) in reports/observer_figures.py.

Style rules: each law has a colour and a line style (NFTSMC2 dashed, so that it stays
visible where it lies on NFTSMC1; where whole paths overlap, NFTSMC1 is also drawn wider
underneath); legends sit below the panels, never on the data; small errors are shown as
|e| on a log axis whose range comes from the data; a signal that switches every step is
drawn as its envelope per window, never sample by sample over a whole run.

Resolution: PNGs at `DPI` (110) unless `set_dpi` (the workflow's `figures: {dpi: N}`) asks
for another, e.g. 300 for print; the SVGs are vector graphics either way.
"""

from __future__ import annotations

import io
from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import controllers  # noqa: E402  (controllers.LAWS: the registry, read at each use)
from filerules import atomic_write_bytes  # noqa: E402
from reports.numbers import fmt_number  # noqa: E402


class _LawStyle(dict):
    """Fixed entries for the known laws; any other registered law (controllers.LAWS, read
    at each lookup: also a law registered after this module was imported) gets one derived
    from its place in the registry, so a new law needs no edit here."""

    def __init__(self, fixed: dict, derive):
        super().__init__(fixed)
        self._derive = derive

    def __missing__(self, law: str):
        laws = controllers.LAWS
        if law not in laws:
            raise KeyError(law)
        return self._derive(laws.index(law))

    def get(self, law, default=None):
        return self[law] if law in self or law in controllers.LAWS else default


class _DrawOrder(Sequence):
    """The laws in drawing order, the proposed law last (on top), any law of the registry
    that has no fixed place first; computed from the registry at each use."""

    LAST = ("CTC", "NFTSMC1", "NFTSMC2", "FxNTSMC")

    def _laws(self) -> tuple[str, ...]:
        return (*(law for law in controllers.LAWS if law not in self.LAST), *self.LAST)

    def __getitem__(self, i):
        return self._laws()[i]

    def __len__(self) -> int:
        return len(self._laws())


_PALETTE = ("#d68910", "#17a589", "#884ea0", "#7f8c8d", "#a04000", "#1f618d")
COLORS = _LawStyle({"FxNTSMC": "#c0392b", "NFTSMC1": "#2471a3", "NFTSMC2": "#229954",
                    "CTC": "#7d3c98", "ref": "#222222"},
                   lambda i: _PALETTE[i % len(_PALETTE)])
LINESTYLES = _LawStyle({"FxNTSMC": "-", "NFTSMC1": "-", "NFTSMC2": (0, (5, 2.5)),
                        "CTC": (0, (6, 1.5, 1.5, 1.5))},
                       lambda i: (0, (2 + i % 3, 1.5)))
MARKERS = _LawStyle({"FxNTSMC": "o", "NFTSMC1": "s", "NFTSMC2": "^", "CTC": "D"},
                    lambda i: "vP*Xph"[i % 6])
# the proposed law on top; any other registered law below the known ones
DRAW_ORDER = _DrawOrder()
# Line width multipliers: NFTSMC1, drawn first among the baselines, is wide and translucent
# so that NFTSMC2's dashes on top of it leave it visible where the two coincide (paths, the
# animation).
WIDTH = _LawStyle({"NFTSMC1": 2.4, "NFTSMC2": 1.2, "FxNTSMC": 1.0, "CTC": 1.2},
                  lambda i: 1.0)
ALPHA = _LawStyle({"NFTSMC1": 0.55, "NFTSMC2": 0.95, "FxNTSMC": 0.95, "CTC": 0.9},
                  lambda i: 0.9)
DPI = 110
DPI_RANGE = (50, 1200)
SET_TITLES = {"paper": "paper gains (Table 3)",
              "equal-gain": "equal-gain set (FxNTSMC's B = 13.1, the baselines' q̄ + B)"}
plt.rcParams.update({"figure.dpi": DPI, "savefig.dpi": DPI, "font.size": 9,
                     "axes.grid": True, "grid.alpha": 0.3, "svg.hashsalt": "fxsmc",
                     "svg.fonttype": "none"})


def set_dpi(dpi: int | None) -> int:
    """The PNGs' resolution from now on (None: `DPI`); returns it. Raises ValueError for
    anything but a whole number in `DPI_RANGE`."""
    if dpi is None:
        dpi = DPI
    if isinstance(dpi, bool) or not isinstance(dpi, int) or not (
            DPI_RANGE[0] <= dpi <= DPI_RANGE[1]):
        raise ValueError(f"figures.dpi: {dpi!r} is not a whole number of dots per inch in "
                         f"{DPI_RANGE[0]}..{DPI_RANGE[1]}")
    plt.rcParams["savefig.dpi"] = dpi
    return dpi


def configure(config: dict | None) -> int:
    """`set_dpi` from a workflow config's `figures: {dpi: N}` (absent: `DPI`)."""
    figures = (config or {}).get("figures") or {}
    return set_dpi(figures.get("dpi") if isinstance(figures, dict) else figures)


def style(law: str, **kw) -> dict:
    """Colour and line style of `law` (plus any matplotlib keywords)."""
    return {"color": COLORS.get(law, "k"), "ls": LINESTYLES.get(law, "-"), **kw}


def _ordered(runs: Mapping) -> list:
    return sorted(runs.items(), key=lambda kv: DRAW_ORDER.index(kv[0]) if kv[0] in DRAW_ORDER
                  else len(DRAW_ORDER))


def legend_below(fig, ax, ncol: int | None = None) -> None:
    """One legend for the figure, in a row below the panels (never on the data)."""
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="outside lower center", ncol=ncol or len(handles),
                   frameon=False)


def title(fig, text: str, pset: str | None = None) -> None:
    fig.suptitle(text if pset is None else f"{text} — {SET_TITLES.get(pset, pset)}")


def save(fig, stem: str | Path) -> list[Path]:
    """`<stem>.png` and `<stem>.svg`, atomically; closes `fig`.

    The PNG is matplotlib's `savefig(bbox_inches="tight")`: its layout (constrained, where
    the figure asks for it) is solved at the PNG's resolution. The SVG then takes that
    layout and that crop instead of solving both again at its own 72 dpi, which cost
    about as much as the PNG and gave margins a few points off the PNG's (up to 13 pt in
    width, Figure 3): the SVG is the PNG's figure, its size the PNG's in inches."""
    stem = Path(stem)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", bbox_inches="tight", metadata={"Software": None})
    out = [atomic_write_bytes(stem.with_suffix(".png"), buf.getvalue())]
    dpi = plt.rcParams["savefig.dpi"]
    dpi, shown = (fig.dpi if dpi == "figure" else dpi), fig.dpi
    fig.dpi = dpi  # the PNG's crop, measured as the PNG measured it
    try:
        crop = fig.get_tightbbox(fig.canvas.get_renderer()).padded(
            plt.rcParams["savefig.pad_inches"])
    finally:
        fig.dpi = shown
    fig.set_layout_engine("none")  # the axes stay where the PNG's solve put them
    buf = io.BytesIO()
    fig.savefig(buf, format="svg", bbox_inches=crop, metadata={"Date": None})
    out.append(atomic_write_bytes(stem.with_suffix(".svg"), buf.getvalue()))
    plt.close(fig)
    return out


def _cols(df, base: str) -> np.ndarray:
    n = sum(1 for c in df.columns if c.startswith(f"{base}["))
    return df[[f"{base}[{i + 1}]" for i in range(n)]].to_numpy()


def log_floor(series) -> float:
    """Lower limit of a log axis of |e|: a decade below the smallest median |e| of the
    series. Each series' typical level then sits at least a decade above the bottom, the
    samples at zero crossings (down to 1e-300) are clipped instead of stretching the axis
    over decades of nothing, and a 1e-5 noise floor stays visibly below 1e-3 excursions."""
    medians = []
    for v in series:
        a = np.abs(np.ravel(v))
        a = a[np.isfinite(a) & (a > 0)]
        if a.size:
            medians.append(float(np.median(a)))
    if not medians:
        return 1e-12
    return float(10 ** (np.floor(np.log10(min(medians))) - 1))


def fig5_path3d(runs: Mapping[str, Mapping], stem, pset: str = "paper") -> list[Path]:
    """The reference circle and the tool paths of the laws (Figure 5).

    The laws' paths coincide for most of the run, so each is told apart by colour, line
    style, width (NFTSMC1 wide and translucent underneath) and its marker every
    `len / 12` samples; the start: one star when every law starts at the same point (the
    paper case), else one marker per law, all in the legend."""
    fig = plt.figure(figsize=(6.5, 6.2), layout="constrained")
    ax = fig.add_subplot(projection="3d")
    ref = None
    starts = {}
    for law, frames in _ordered(runs):
        ee = frames["/ee"]
        x = _cols(ee, "x")
        ref = _cols(ee, "x_d")
        every = max(1, len(x) // 12)
        ax.plot(x[:, 0], x[:, 1], x[:, 2], lw=1.0 * WIDTH.get(law, 1.0),
                alpha=ALPHA.get(law, 1.0), marker=MARKERS.get(law, "o"), ms=4,
                markevery=(every // 3 * DRAW_ORDER.index(law) if law in DRAW_ORDER else 0,
                           every), label=law, **style(law))
        starts[law] = x[0]
    if ref is not None:
        ax.plot(ref[:, 0], ref[:, 1], ref[:, 2], color=COLORS["ref"], lw=1.4, ls=":",
                label="reference")
    points = np.array(list(starts.values()))
    if len(points) and np.ptp(points, axis=0).max() < 1e-6:
        ax.scatter(*points[0], color="k", marker="*", s=90, depthshade=False, zorder=5,
                   label=f"start p(0), all {len(points)} laws")
    else:
        for law, p0 in starts.items():
            ax.scatter(*p0, color=COLORS.get(law, "k"), marker=MARKERS.get(law, "o"), s=40,
                       edgecolors="k", depthshade=False, label=f"start, {law}")
    ax.set_xlabel("X (m)")
    ax.set_ylabel("Y (m)")
    ax.set_zlabel("Z (m)")
    title(fig, "Figure 5: reference and tool paths", pset)
    legend_below(fig, ax, ncol=3)
    return save(fig, stem)


ABS_WINDOW_S = 0.05  # the |e| panels: RMS and min-max of |e| per 50 ms
ABS_ZORDER = {"FxNTSMC": 2, "NFTSMC1": 3, "NFTSMC2": 4}  # the proposed law's band lowest


def abs_envelope(t: np.ndarray, y: np.ndarray, window_s: float = ABS_WINDOW_S):
    """Per window of `window_s`: (centre time, min |y|, RMS of y, max |y|). An error that
    chatters every step fills a sample-by-sample log plot solid over a decade; its RMS
    per window is a line and its min-max a band, which leave the other laws visible."""
    a = np.abs(np.asarray(y, dtype=float))
    tb, lo, _mean, hi = envelope(t, a, window_s)
    _tb, _lo, ms, _hi = envelope(t, a**2, window_s)
    return tb, lo, np.sqrt(ms), hi


def _error_grid(runs, stem, kind: str, text: str, pset: str) -> list[Path]:
    """Left: the signed error over the whole run; right: |e| over Table 4's window on a
    log axis whose bottom is a decade below the smallest errors that matter (log_floor),
    as its RMS (line) and min-max (translucent band) per `ABS_WINDOW_S`, the proposed law
    drawn first so that the baselines stay on top of its band."""
    labels = ("e_x (m)", "e_y (m)", "e_z (m)") if kind == "cart" else None
    first = next(iter(runs.values()))
    n = 3 if kind == "cart" else _cols(first["/joint_state"], "q").shape[1]
    fig, axes = plt.subplots(n, 2, figsize=(10, 2.0 * n + 0.6), sharex="col",
                             gridspec_kw={"width_ratios": [1, 1.4]}, layout="constrained")
    axes = np.atleast_2d(axes)
    late_abs = [[] for _ in range(n)]
    for law, frames in _ordered(runs):
        if kind == "cart":
            ee = frames["/ee"]
            t = ee["t"].to_numpy()
            e = _cols(ee, "x") - _cols(ee, "x_d")
        else:
            js, rf = frames["/joint_state"], frames["/reference"]
            t = js["t"].to_numpy()
            e = _cols(js, "q") - _cols(rf, "q_d")
        late = t >= 2.0
        z = ABS_ZORDER.get(law, 5)
        for i in range(n):
            axes[i, 0].plot(t, e[:, i], lw=0.9, label=law, **style(law))
            tb, lo, rms, hi = abs_envelope(t[late], e[late, i])
            axes[i, 1].fill_between(tb, np.maximum(lo, 1e-300), hi, color=COLORS.get(law, "k"),
                                    alpha=0.18, lw=0, zorder=z)
            axes[i, 1].plot(tb, rms, lw=1.0, label=law, zorder=z + 0.5, **style(law))
            late_abs[i].append(e[late, i])
    unit = "m" if kind == "cart" else "rad"
    for i in range(n):
        axes[i, 0].set_ylabel(labels[i] if labels else f"e_{i + 1} (rad)")
        axes[i, 1].set_yscale("log")
        if late_abs[i]:
            axes[i, 1].set_ylim(bottom=log_floor(late_abs[i]))
        axes[i, 1].set_ylabel(f"|{(labels[i] if labels else f'e_{i + 1}').split(' ')[0]}| "
                              f"({unit})")
    axes[0, 0].set_title("whole run")
    axes[0, 1].set_title(f"t ≥ 2 s (Table 4's window), |e| per {ABS_WINDOW_S * 1e3:g} ms: "
                         "RMS (line), min-max (band)")
    axes[-1, 0].set_xlabel("t (s)")
    axes[-1, 1].set_xlabel("t (s)")
    title(fig, text, pset)
    legend_below(fig, axes[0, 0])
    return save(fig, stem)


def fig6_cartesian_errors(runs, stem, pset: str = "paper") -> list[Path]:
    return _error_grid(runs, stem, "cart", "Figure 6: tool-point errors", pset)


def fig7_joint_errors(runs, stem, pset: str = "paper") -> list[Path]:
    return _error_grid(runs, stem, "joint", "Figure 7: joint errors", pset)


def envelope(t: np.ndarray, y: np.ndarray, window_s: float = 0.1):
    """Per window of `window_s`: (centre time, min, mean, max) of y. A torque that switches
    every step fills a whole-run plot solid; its envelope and mean stay readable."""
    k = max(1, int(round(window_s / float(np.median(np.diff(t)))))) if len(t) > 1 else 1
    m = len(t) // k
    if m == 0:
        return t, y, y, y
    tb = t[: m * k].reshape(m, k).mean(axis=1)
    yb = y[: m * k].reshape(m, k)
    return tb, yb.min(axis=1), yb.mean(axis=1), yb.max(axis=1)


HATCHED_BANDS = {"NFTSMC2": "////"}  # the baselines' torque bands nearly coincide


def chattering_index(t: np.ndarray, tau: np.ndarray, window_s=(2.0, 20.0)) -> float:
    """The chattering of `fxsmc metrics` summed over the joints (N m/s): the total
    variation of tau over the window divided by the window's length (reports.metrics)."""
    t1 = min(float(window_s[1]), float(t[-1]))
    win = (t >= window_s[0] - 1e-9) & (t <= t1 + 1e-9)
    if win.sum() < 2:
        return float("nan")
    span = float(t[win][-1] - t[win][0])
    return float(np.sum(np.abs(np.diff(tau[win], axis=0))) / span)


def _clip_note(ax, lo, hi, extremes) -> None:
    """Say in the panel what its robust y range leaves out (the first instants' spike):
    the lowest value below `lo` and the highest above `hi`, with law and time."""
    notes = []
    low = min(extremes, key=lambda e: e[1], default=None)
    high = max(extremes, key=lambda e: e[1], default=None)
    for name, e, out in (("min", low, low is not None and low[1] < lo),
                         ("max", high, high is not None and high[1] > hi)):
        if out:
            notes.append(f"{name} {e[1]:.4g} N m ({e[0]}, t = {e[2]:.3g} s)")
    if notes:
        text = ax.text(0.01, 0.03, "clipped: " + "; ".join(notes), transform=ax.transAxes,
                       fontsize=6.5, va="bottom",
                       bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": "#999",
                             "alpha": 0.85})
        text.set_in_layout(False)


def fig8_torques(runs, stem, zoom_s: tuple[float, float] = (5.0, 5.1),
                 pset: str = "paper") -> list[Path]:
    """Torques of the laws: the whole run as the min-max envelope and the mean over
    100 ms windows, and a 100 ms zoom that shows the chattering step by step (Figure 8).

    The y range of each joint is the 0.5-99.5 % percentiles of all the laws' torques (the
    first milliseconds' spike would otherwise flatten the rest); what it clips is said in
    the panel. Each law's band has its colour and an edge of its own line style; the
    legend gives each law's chattering index (reports.metrics: N m/s, summed over the
    joints, t ≥ 2 s), the number the title promises."""
    first = next(iter(runs.values()))
    n = _cols(first["/control"], "tau").shape[1]
    t_end = float(first["/control"]["t"].iloc[-1])
    if t_end < zoom_s[1]:  # a run shorter than the zoom's window: its last 100 ms
        span = zoom_s[1] - zoom_s[0]
        zoom_s = (max(0.0, t_end - span), t_end)
    fig, axes = plt.subplots(n, 2, figsize=(10, 2.0 * n + 0.8),
                             gridspec_kw={"width_ratios": [1.4, 1]}, layout="constrained")
    axes = np.atleast_2d(axes)
    every = [[] for _ in range(n)]
    extremes = [[] for _ in range(n)]
    for law, frames in _ordered(runs):
        c = frames["/control"]
        t = c["t"].to_numpy()
        tau = _cols(c, "tau")
        z = (t >= zoom_s[0]) & (t <= zoom_s[1])
        label = f"{law}: chattering {fmt_number(chattering_index(t, tau))} N m/s"
        for i in range(n):
            tb, lo, mean, hi = envelope(t, tau[:, i])
            color = COLORS.get(law, "k")
            if law in HATCHED_BANDS:  # on a band it would share: hatched, not filled
                axes[i, 0].fill_between(tb, lo, hi, facecolor="none", edgecolor=color,
                                        hatch=HATCHED_BANDS[law], lw=0, alpha=0.5)
            else:
                axes[i, 0].fill_between(tb, lo, hi, facecolor=color, alpha=0.12, lw=0)
            for edge in (lo, hi):
                axes[i, 0].plot(tb, edge, color=color, lw=0.5, alpha=0.8,
                                ls=LINESTYLES.get(law, "-"))
            axes[i, 0].plot(tb, mean, lw=1.1, label=label, **style(law))
            axes[i, 1].plot(t[z], tau[z, i], lw=0.8, label=label, drawstyle="steps-post",
                            **style(law))
            every[i].append(tau[:, i])
            k_lo, k_hi = int(np.argmin(tau[:, i])), int(np.argmax(tau[:, i]))
            extremes[i] += [(law, float(tau[k_lo, i]), float(t[k_lo])),
                            (law, float(tau[k_hi, i]), float(t[k_hi]))]
    for i in range(n):
        lo, hi = np.percentile(np.concatenate(every[i]), [0.5, 99.5])
        pad = 0.15 * (hi - lo) or 1.0
        axes[i, 0].set_ylim(lo - pad, hi + pad)
        _clip_note(axes[i, 0], lo - pad, hi + pad, extremes[i])
        axes[i, 0].set_ylabel(f"τ_{i + 1} (N m)")
    axes[0, 0].set_title("whole run: mean (line) and min-max (band, edges) per 100 ms; "
                         "y: 0.5-99.5 %", fontsize=8.5)
    axes[0, 1].set_title(f"zoom {zoom_s[0]:.3g}-{zoom_s[1]:.3g} s (held torque per step)")
    axes[-1, 0].set_xlabel("t (s)")
    axes[-1, 1].set_xlabel("t (s)")
    title(fig, "Figure 8: control torques and chattering", pset)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    keep = [(h, lab) for h, lab in zip(handles, labels, strict=True) if not lab.startswith("_")]
    fig.legend([h for h, _ in keep], [lab for _, lab in keep], loc="outside lower center",
               ncol=len(keep), frameon=False, fontsize=8)
    return save(fig, stem)


def group_title(set_title: str, param_set: str, labels_by_law: dict[str, str]) -> str:
    """A figure's set title (SET_TITLES) with the label of every law whose overrides change the set
    (`cosim.labels.set_label`): 'paper gains (Table 3); NFTSMC2: paper-K26'; the set title
    alone when none does."""
    changed = [f"{law}: {label}" for law, label in labels_by_law.items() if label != param_set]
    return "; ".join([set_title, *changed])
