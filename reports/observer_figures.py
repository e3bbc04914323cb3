"""Figures 3 and 4: the FxDO's estimates beside what they estimate, each joint with the
estimation error (estimate − true) in a panel of its own below it (its min-max and mean
per 50 ms: the error switches step by step, which sample by sample fills the panel solid).

On the scale of the signals the estimate covers the true curve wherever the observer is
good, so the overlay alone cannot show how good: the error panel can (its y range: the
0.5-99.5 % percentiles of the error after `ERROR_FROM_S`, so that the first instants'
convergence does not flatten the rest; its RMS over Table 4's window is in its title).
Same style and output as reports/figures.py.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from reports.figures import COLORS, _cols, envelope, plt, save, title
from reports.numbers import fmt_number

ERROR_FROM_S = 0.5  # the error panel's y range ignores the observer's first 0.5 s
WINDOW_S = (2.0, 20.0)  # Table 4's window, for the error's RMS
ERROR_WINDOW_S = 0.05  # the error chatters step by step: drawn per 50 ms window


def robust_limits(y: np.ndarray, pct=(0.5, 99.5), pad: float = 0.15) -> tuple[float, float]:
    """(low, high) covering the pct percentiles of y, padded by `pad` of the span."""
    y = np.asarray(y, dtype=float)
    y = y[np.isfinite(y)]
    if y.size == 0:
        return -1.0, 1.0
    lo, hi = np.percentile(y, pct)
    span = hi - lo
    if span <= 0:
        span = abs(hi) or 1.0
    return float(lo - pad * span), float(hi + pad * span)


def _estimate_figure(t, true, est, stem, *, unit: str, names: tuple[str, str, str],
                     text: str, clip_signal: bool, pset: str = "paper") -> list[Path]:
    """Per joint: true and estimate (top), estimate − true (below). names: labels of the
    true signal, the estimate and the error."""
    n = true.shape[1]
    fig, axes = plt.subplots(2 * n, 1, figsize=(7, 2.6 * n), sharex=True, layout="constrained",
                             gridspec_kw={"height_ratios": [2, 1] * n})
    err = est - true
    late = t >= ERROR_FROM_S
    win = (t >= WINDOW_S[0]) & (t <= WINDOW_S[1])
    for i in range(n):
        ax, ax_e = axes[2 * i], axes[2 * i + 1]
        ax.plot(t, true[:, i], color=COLORS["ref"], lw=1.2, label=names[0])
        ax.plot(t, est[:, i], color=COLORS["FxNTSMC"], lw=0.9, ls="--", label=names[1])
        if clip_signal:
            ax.set_ylim(*robust_limits(np.concatenate([true[late, i], est[late, i]])))
        ax.set_ylabel(f"joint {i + 1}\n({unit})")
        tb, lo, mean, hi = envelope(t, err[:, i], ERROR_WINDOW_S)
        ax_e.fill_between(tb, lo, hi, color=COLORS["FxNTSMC"], alpha=0.3, lw=0)
        ax_e.plot(tb, mean, color=COLORS["FxNTSMC"], lw=0.8,
                  label=f"{names[2]}: mean (line), min-max (band) per "
                        f"{ERROR_WINDOW_S * 1e3:g} ms")
        ax_e.axhline(0.0, color=COLORS["ref"], lw=0.6)
        ax_e.set_ylim(*robust_limits(err[late, i] if late.any() else err[:, i]))
        ax_e.set_ylabel(f"error\n({unit})")
        if win.sum() > 1:
            rms = float(np.sqrt(np.mean(err[win, i] ** 2)))
            # the recording's last sample is the start of the run's last step: the window
            # ends one step later, at 20 s (a shorter run: its own end), as Table 4 says
            h = float(t[1] - t[0])
            end = min(WINDOW_S[1], float(f"{float(t[win][-1]) + h:.9g}"))
            ax_e.set_title(f"{names[2]}, joint {i + 1}: RMS over [{WINDOW_S[0]:g}, "
                           f"{end:g}] s = {fmt_number(rms)} {unit}", fontsize=8, loc="left")
    axes[-1].set_xlabel("t (s)")
    title(fig, text, pset)
    handles = [h for ax in axes[:2] for h in ax.get_legend_handles_labels()[0]]
    fig.legend(handles, [h.get_label() for h in handles], loc="outside lower center",
               ncol=len(handles), frameon=False)
    return save(fig, stem)


def fig3_velocity(frames: Mapping, stem, pset: str = "paper") -> list[Path]:
    """Measured joint velocity ṗ and the FxDO's estimate v̂2 (Figure 3), and v̂2 − ṗ."""
    js, ob = frames["/joint_state"], frames["/observer"]
    return _estimate_figure(
        js["t"].to_numpy(), _cols(js, "dq"), _cols(ob, "v2_hat"), stem, unit="rad/s",
        names=("measured $\\dot p$", "observed $\\hat v_2$", "$\\hat v_2 - \\dot p$"),
        text="Figure 3: measured velocity and the observer's estimate (FxNTSMC)",
        clip_signal=False, pset=pset)


def fig4_uncertainty(frames: Mapping, stem, pset: str = "paper") -> list[Path]:
    """True lumped uncertainty δ and the FxDO's estimate δ̂ (Figure 4), and δ̂ − δ; the
    signal panels' y range: the 0.5-99.5 % percentiles after the first 0.5 s."""
    un, ob = frames["/uncertainty"], frames["/observer"]
    return _estimate_figure(
        un["t"].to_numpy(), _cols(un, "delta"), _cols(ob, "delta_hat"), stem, unit="rad/s²",
        names=("true $\\delta$", "estimate $\\hat\\delta$", "$\\hat\\delta - \\delta$"),
        text="Figure 4: lumped uncertainty and its estimate (FxNTSMC; y ranges: 0.5-99.5 %)",
        clip_signal=True, pset=pset)
