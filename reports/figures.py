"""The paper's Figures 3-8 for the paper case, from the recordings; the shared style.

Every function takes already-read data (DataFrames from `cosim.recording.read_run`) and
writes `<stem>.png` and `<stem>.svg` atomically; it returns the paths. The sweep figures
(from the Table 4 frame) are in reports/sweep_figures.py.

Style rules: each law has a colour and a line style (NFTSMC2 dashed, so that it stays
visible where it lies on NFTSMC1); legends sit below the panels, never on the data; small
errors are shown as |e| on a log axis whose range comes from the data.
"""

from __future__ import annotations

import io
from collections.abc import Mapping
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from controllers.params import LAWS  # noqa: E402
from plant.files import atomic_write_bytes  # noqa: E402


class _LawStyle(dict):
    """Fixed entries for the known laws; any other registered law (controllers.params.LAWS)
    gets one derived from its place in the registry, so a new law needs no edit here."""

    def __init__(self, fixed: dict, derive):
        super().__init__(fixed)
        self._derive = derive

    def __missing__(self, law: str):
        if law not in LAWS:
            raise KeyError(law)
        return self._derive(LAWS.index(law))

    def get(self, law, default=None):
        return self[law] if law in self or law in LAWS else default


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
DRAW_ORDER = (*(law for law in LAWS if law not in ("CTC", "NFTSMC1", "NFTSMC2", "FxNTSMC")),
              "CTC", "NFTSMC1", "NFTSMC2", "FxNTSMC")
SET_TITLES = {"paper": "paper gains (Table 3)",
              "equal-gain": "equal-gain set (FxNTSMC's B = 13.1, the baselines' q̄ + B)"}
plt.rcParams.update({"figure.dpi": 110, "savefig.dpi": 110, "font.size": 9,
                     "axes.grid": True, "grid.alpha": 0.3, "svg.hashsalt": "fxsmc",
                     "svg.fonttype": "none"})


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
    stem = Path(stem)
    out = []
    for ext in ("png", "svg"):
        buf = io.BytesIO()
        meta = {"Date": None} if ext == "svg" else {"Software": None}
        fig.savefig(buf, format=ext, bbox_inches="tight", metadata=meta)
        out.append(atomic_write_bytes(stem.with_suffix(f".{ext}"), buf.getvalue()))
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


def fig3_velocity(frames: Mapping, stem) -> list[Path]:
    """Measured joint velocity and the FxDO's estimate v2_hat (Figure 3)."""
    js, ob = frames["/joint_state"], frames["/observer"]
    t = js["t"].to_numpy()
    dq, vh = _cols(js, "dq"), _cols(ob, "v2_hat")
    n = dq.shape[1]
    fig, axes = plt.subplots(n, 1, figsize=(7, 1.9 * n), sharex=True, layout="constrained")
    axes = np.atleast_1d(axes)
    for i, ax in enumerate(axes):
        ax.plot(t, dq[:, i], color=COLORS["ref"], lw=1.2, label="measured $\\dot p$")
        ax.plot(t, vh[:, i], color=COLORS["FxNTSMC"], lw=0.9, ls="--",
                label="observed $\\hat v_2$")
        ax.set_ylabel(f"joint {i + 1} (rad/s)")
    axes[-1].set_xlabel("t (s)")
    title(fig, "Figure 3: measured velocity and the observer's estimate (FxNTSMC)", "paper")
    legend_below(fig, axes[0])
    return save(fig, stem)


def fig4_uncertainty(frames: Mapping, stem) -> list[Path]:
    """True lumped uncertainty delta and the FxDO's estimate delta_hat (Figure 4)."""
    un, ob = frames["/uncertainty"], frames["/observer"]
    t = un["t"].to_numpy()
    d, dh = _cols(un, "delta"), _cols(ob, "delta_hat")
    n = d.shape[1]
    fig, axes = plt.subplots(n, 1, figsize=(7, 1.9 * n), sharex=True, layout="constrained")
    axes = np.atleast_1d(axes)
    for i, ax in enumerate(axes):
        ax.plot(t, d[:, i], color=COLORS["ref"], lw=0.8, label="true $\\delta$")
        ax.plot(t, dh[:, i], color=COLORS["FxNTSMC"], lw=0.9, ls="--",
                label="estimate $\\hat\\delta$")
        lo, hi = np.percentile(np.concatenate([d[:, i], dh[:, i]]), [0.5, 99.5])
        pad = 0.15 * (hi - lo + 1e-9)
        ax.set_ylim(lo - pad, hi + pad)
        ax.set_ylabel(f"joint {i + 1} (rad/s²)")
    axes[-1].set_xlabel("t (s)")
    title(fig, "Figure 4: lumped uncertainty and its estimate (FxNTSMC; y range: 0.5-99.5 %)",
          "paper")
    legend_below(fig, axes[0])
    return save(fig, stem)


def fig5_path3d(runs: Mapping[str, Mapping], stem, pset: str = "paper") -> list[Path]:
    """The reference circle and the tool paths of the three laws (Figure 5)."""
    fig = plt.figure(figsize=(6.5, 5.8), layout="constrained")
    ax = fig.add_subplot(projection="3d")
    ref = None
    for law, frames in _ordered(runs):
        ee = frames["/ee"]
        x = _cols(ee, "x")
        ref = _cols(ee, "x_d")
        ax.plot(x[:, 0], x[:, 1], x[:, 2], lw=1.0, label=law, **style(law))
        ax.scatter(*x[0], color=COLORS[law], marker=MARKERS[law], s=14)
    if ref is not None:
        ax.plot(ref[:, 0], ref[:, 1], ref[:, 2], color=COLORS["ref"], lw=1.4, ls=":",
                label="reference")
    ax.set_xlabel("X (m)")
    ax.set_ylabel("Y (m)")
    ax.set_zlabel("Z (m)")
    title(fig, "Figure 5: reference and tool paths (markers: start)", pset)
    legend_below(fig, ax)
    return save(fig, stem)


def _error_grid(runs, stem, kind: str, text: str, pset: str) -> list[Path]:
    """Left: the signed error over the whole run; right: |e| over Table 4's window on a
    log axis whose bottom is a decade below the smallest errors that matter (log_floor)."""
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
        for i in range(n):
            axes[i, 0].plot(t, e[:, i], lw=0.9, label=law, **style(law))
            axes[i, 1].plot(t[late], np.abs(e[late, i]), lw=0.7, label=law, **style(law))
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
    axes[0, 1].set_title("t ≥ 2 s (Table 4's window), |e| on a log scale")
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


def fig8_torques(runs, stem, zoom_s: tuple[float, float] = (5.0, 5.1),
                 pset: str = "paper") -> list[Path]:
    """Torques of the three laws: the whole run as the min-max envelope and the mean over
    100 ms windows, and a 100 ms zoom that shows the chattering step by step (Figure 8)."""
    first = next(iter(runs.values()))
    n = _cols(first["/control"], "tau").shape[1]
    fig, axes = plt.subplots(n, 2, figsize=(10, 2.0 * n + 0.6),
                             gridspec_kw={"width_ratios": [1.4, 1]}, layout="constrained")
    axes = np.atleast_2d(axes)
    for law, frames in _ordered(runs):
        c = frames["/control"]
        t = c["t"].to_numpy()
        tau = _cols(c, "tau")
        z = (t >= zoom_s[0]) & (t <= zoom_s[1])
        for i in range(n):
            tb, lo, mean, hi = envelope(t, tau[:, i])
            axes[i, 0].fill_between(tb, lo, hi, color=COLORS[law], alpha=0.18, lw=0)
            axes[i, 0].plot(tb, mean, lw=0.9, label=law, **style(law))
            axes[i, 1].plot(t[z], tau[z, i], lw=0.8, label=law, drawstyle="steps-post",
                            **style(law))
    for i in range(n):
        axes[i, 0].set_ylabel(f"τ_{i + 1} (N m)")
    axes[0, 0].set_title("whole run: mean (line) and min-max (band) per 100 ms")
    axes[0, 1].set_title(f"zoom {zoom_s[0]:g}-{zoom_s[1]:g} s (held torque per step)")
    axes[-1, 0].set_xlabel("t (s)")
    axes[-1, 1].set_xlabel("t (s)")
    title(fig, "Figure 8: control torques and chattering", pset)
    legend_below(fig, axes[0, 0])
    return save(fig, stem)
