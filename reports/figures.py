"""The paper's Figures 3-8 for the paper case, and the sweep figures, from recordings/metrics.

Every function takes already-read data (DataFrames from `cosim.recorder.read_run`, the
Table 4 frame) and writes `<stem>.png` and `<stem>.svg` atomically; it returns the paths.
"""

from __future__ import annotations

import io
from collections.abc import Mapping
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from reports.atomic import atomic_write_bytes  # noqa: E402

COLORS = {"FxNTSMC": "#c0392b", "NFTSMC1": "#2471a3", "NFTSMC2": "#229954", "ref": "#222222"}
LAWS = ("FxNTSMC", "NFTSMC1", "NFTSMC2")
DRAW_ORDER = ("NFTSMC1", "NFTSMC2", "FxNTSMC")  # the proposed law on top


def _ordered(runs: Mapping) -> list:
    return sorted(runs.items(), key=lambda kv: DRAW_ORDER.index(kv[0]) if kv[0] in DRAW_ORDER
                  else len(DRAW_ORDER))
plt.rcParams.update({"figure.dpi": 110, "savefig.dpi": 110, "font.size": 9,
                     "axes.grid": True, "grid.alpha": 0.3, "svg.hashsalt": "fxsmc",
                     "svg.fonttype": "none"})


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


def _cols(df: pd.DataFrame, base: str) -> np.ndarray:
    n = sum(1 for c in df.columns if c.startswith(f"{base}["))
    return df[[f"{base}[{i + 1}]" for i in range(n)]].to_numpy()


def fig3_velocity(frames: Mapping, stem) -> list[Path]:
    """Measured joint velocity and the FxDO's estimate v2_hat (Figure 3)."""
    js, ob = frames["/joint_state"], frames["/observer"]
    t = js["t"].to_numpy()
    dq, vh = _cols(js, "dq"), _cols(ob, "v2_hat")
    n = dq.shape[1]
    fig, axes = plt.subplots(n, 1, figsize=(7, 1.9 * n), sharex=True)
    for i, ax in enumerate(np.atleast_1d(axes)):
        ax.plot(t, dq[:, i], color=COLORS["ref"], lw=1.2, label="measured $\\dot p$")
        ax.plot(t, vh[:, i], color=COLORS["FxNTSMC"], lw=0.9, ls="--", label="observed $\\hat v_2$")
        ax.set_ylabel(f"joint {i + 1} (rad/s)")
    np.atleast_1d(axes)[0].legend(loc="upper right", ncol=2)
    np.atleast_1d(axes)[-1].set_xlabel("t (s)")
    fig.suptitle("Figure 3: measured velocity and the observer's estimate (FxNTSMC)")
    return save(fig, stem)


def fig4_uncertainty(frames: Mapping, stem) -> list[Path]:
    """True lumped uncertainty delta and the FxDO's estimate delta_hat (Figure 4)."""
    un, ob = frames["/uncertainty"], frames["/observer"]
    t = un["t"].to_numpy()
    d, dh = _cols(un, "delta"), _cols(ob, "delta_hat")
    n = d.shape[1]
    fig, axes = plt.subplots(n, 1, figsize=(7, 1.9 * n), sharex=True)
    for i, ax in enumerate(np.atleast_1d(axes)):
        ax.plot(t, d[:, i], color=COLORS["ref"], lw=0.8, label="true $\\delta$")
        ax.plot(t, dh[:, i], color=COLORS["FxNTSMC"], lw=0.9, ls="--",
                label="estimate $\\hat\\delta$")
        lo, hi = np.percentile(np.concatenate([d[:, i], dh[:, i]]), [0.5, 99.5])
        pad = 0.15 * (hi - lo + 1e-9)
        ax.set_ylim(lo - pad, hi + pad)
        ax.set_ylabel(f"joint {i + 1} (rad/s²)")
    np.atleast_1d(axes)[0].legend(loc="upper right", ncol=2)
    np.atleast_1d(axes)[-1].set_xlabel("t (s)")
    fig.suptitle("Figure 4: lumped uncertainty and its estimate (FxNTSMC; y range: 0.5-99.5 %)")
    return save(fig, stem)


def fig5_path3d(runs: Mapping[str, Mapping], stem) -> list[Path]:
    """The reference circle and the tool paths of the three laws (Figure 5)."""
    fig = plt.figure(figsize=(6.5, 5.5))
    ax = fig.add_subplot(projection="3d")
    ref = None
    for law, frames in _ordered(runs):
        ee = frames["/ee"]
        x = _cols(ee, "x")
        ref = _cols(ee, "x_d")
        ax.plot(x[:, 0], x[:, 1], x[:, 2], color=COLORS[law], lw=1.0, label=law)
        ax.scatter(*x[0], color=COLORS[law], s=12)
    if ref is not None:
        ax.plot(ref[:, 0], ref[:, 1], ref[:, 2], color=COLORS["ref"], lw=1.4, ls="--",
                label="reference")
    ax.set_xlabel("X (m)")
    ax.set_ylabel("Y (m)")
    ax.set_zlabel("Z (m)")
    ax.legend(loc="upper left")
    ax.set_title("Figure 5: reference and actual tool paths (dots: start)")
    return save(fig, stem)


def _error_grid(runs, stem, kind: str, title: str) -> list[Path]:
    labels = ("e_x (m)", "e_y (m)", "e_z (m)") if kind == "cart" else None
    first = next(iter(runs.values()))
    n = 3 if kind == "cart" else _cols(first["/joint_state"], "q").shape[1]
    fig, axes = plt.subplots(n, 2, figsize=(10, 2.0 * n), sharex="col",
                             gridspec_kw={"width_ratios": [1, 1.4]})
    axes = np.atleast_2d(axes)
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
            axes[i, 0].plot(t, e[:, i], color=COLORS[law], lw=0.9, label=law)
            axes[i, 1].plot(t[late], e[late, i], color=COLORS[law], lw=0.7, label=law)
    for i in range(n):
        axes[i, 0].set_ylabel(labels[i] if labels else f"e_{i + 1} (rad)")
        axes[i, 1].set_yscale("symlog", linthresh=1e-5)
    axes[0, 0].set_title("whole run")
    axes[0, 1].set_title("t ≥ 2 s (Table 4's window), symmetric log scale")
    axes[0, 0].legend(loc="upper right")
    axes[-1, 0].set_xlabel("t (s)")
    axes[-1, 1].set_xlabel("t (s)")
    fig.suptitle(title)
    return save(fig, stem)


def fig6_cartesian_errors(runs, stem) -> list[Path]:
    return _error_grid(runs, stem, "cart", "Figure 6: tool-point errors")


def fig7_joint_errors(runs, stem) -> list[Path]:
    return _error_grid(runs, stem, "joint", "Figure 7: joint errors")


def fig8_torques(runs, stem, zoom_s: tuple[float, float] = (5.0, 5.1)) -> list[Path]:
    """Torques of the three laws, with a 100 ms zoom that shows the chattering (Figure 8)."""
    first = next(iter(runs.values()))
    n = _cols(first["/control"], "tau").shape[1]
    fig, axes = plt.subplots(n, 2, figsize=(10, 2.0 * n), gridspec_kw={"width_ratios": [1.4, 1]})
    axes = np.atleast_2d(axes)
    for law, frames in _ordered(runs):
        c = frames["/control"]
        t = c["t"].to_numpy()
        tau = _cols(c, "tau")
        z = (t >= zoom_s[0]) & (t <= zoom_s[1])
        for i in range(n):
            axes[i, 0].plot(t, tau[:, i], color=COLORS[law], lw=0.5, label=law, alpha=0.85)
            axes[i, 1].plot(t[z], tau[z, i], color=COLORS[law], lw=0.8, label=law,
                            drawstyle="steps-post")
    for i in range(n):
        axes[i, 0].set_ylabel(f"τ_{i + 1} (N m)")
    axes[0, 0].set_title("whole run")
    axes[0, 1].set_title(f"zoom {zoom_s[0]:g}-{zoom_s[1]:g} s (held torque per step)")
    axes[0, 0].legend(loc="upper right")
    axes[-1, 0].set_xlabel("t (s)")
    axes[-1, 1].set_xlabel("t (s)")
    fig.suptitle("Figure 8: control torques and chattering")
    return save(fig, stem)


def _joint_rmse_norm(df: pd.DataFrame) -> pd.Series:
    from reports.tables import joint_indices

    cols = [f"rmse_e{i}" for i in joint_indices(df)]
    return np.sqrt((df[cols] ** 2).sum(axis=1))


def rmse_vs_scale(table: pd.DataFrame, stem) -> list[Path]:
    """RMSE (joint-error norm and tool-point norm) against the uncertainty scale s."""
    from reports.tables import in_study

    d = in_study(table, "uncertainty")
    d = d[d["status"] == "completed"].copy()
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    for law in LAWS:
        r = d[d["law"] == law].sort_values("scale")
        if r.empty:
            continue
        axes[0].plot(r["scale"], _joint_rmse_norm(r), "o-", color=COLORS[law], label=law)
        cart = np.sqrt(r["rmse_ex"] ** 2 + r["rmse_ey"] ** 2 + r["rmse_ez"] ** 2)
        axes[1].plot(r["scale"], cart, "o-", color=COLORS[law], label=law)
    for ax, lab in zip(axes, ("‖RMSE(e_1..e_3)‖ (rad)", "‖RMSE(e_x, e_y, e_z)‖ (m)"),
                       strict=True):
        ax.set_yscale("log")
        ax.set_xlabel("uncertainty scale s (nominal model = (1 − s) × true)")
        ax.set_ylabel(lab)
    axes[0].legend()
    fig.suptitle("RMSE over [2, 20] s against the model uncertainty (paper parameters)")
    return save(fig, stem)


def settle_vs_initial_error(table: pd.DataFrame, stem, duration_s: float = 20.0
                            ) -> list[Path]:
    """Max over joints of the settling time (|e| <= 1e-3 rad) against ||e1(0)|| (the table's
    initial_error_norm, read from each recording).

    Runs that never settle are drawn at the top edge (open markers). The dashed line is
    Eq. 23's sliding-phase bound of the FxNTSMC runs' recorded gains (sliding_bound_s; the
    reaching phase has no constant bound, Eq. 35).
    """
    bounds = sorted(set(table.loc[table["law"] == "FxNTSMC", "sliding_bound_s"].dropna()))
    bound_s = bounds[0] if len(bounds) == 1 else None
    fig, ax = plt.subplots(figsize=(7.5, 4.4))
    settle_cols = [c for c in table.columns if c.startswith("settle_s_")]
    band = 0
    for law in LAWS:
        for pset, marker, ls in (("paper", "o", "-"), ("equal-gain", "s", ":")):
            set_col = "param_set" if "param_set" in table else "params"
            r = table[(table["law"] == law) & (table[set_col] == pset)
                      & table["initial_error_norm"].notna()]
            if r.empty:
                continue
            xs = r["initial_error_norm"].to_numpy(dtype=float)
            vals = r[settle_cols].to_numpy(dtype=float)
            never = np.isnan(vals).any(axis=1) | (r["status"] != "completed").to_numpy()
            # never-settled runs sit in a band above the run's end, one row per law and set
            ys = np.where(never, duration_s + 1.0 + 0.8 * band,
                          np.nanmax(np.nan_to_num(vals, nan=0.0), axis=1))
            band += 1
            order = np.argsort(xs)
            ok = ~never[order]
            ax.plot(xs[order][ok], ys[order][ok], ls=ls, color=COLORS[law], lw=1.0)
            if (~never).any():
                ax.scatter(xs[~never], ys[~never], marker=marker, color=COLORS[law],
                           label=f"{law} ({pset})")
            if never.any():
                ax.scatter(xs[never], ys[never], marker=marker, facecolors="none",
                           edgecolors=COLORS[law],
                           label=None if (~never).any() else f"{law} ({pset}), never")
    if bound_s is not None:
        ax.axhline(bound_s, color="k", ls="--", lw=1)
        ax.text(ax.get_xlim()[0], bound_s, f"  Eq. 23 sliding-phase bound {bound_s:.2f} s",
                va="bottom", fontsize=8)
    ax.axhline(duration_s, color="grey", lw=0.8)
    ax.text(ax.get_xlim()[0], duration_s, "  end of run; above: never settled (open markers)",
            va="top", fontsize=8, color="grey")
    ax.set_xlabel("initial joint error ‖e_1(0)‖ (rad)")
    ax.set_ylabel("settling time, max over joints (s)")
    ax.legend(fontsize=7, ncol=2, loc="center right", framealpha=0.9)
    ax.set_title("Settling time (|e_i| ≤ 1e-3 rad for good) against the initial error")
    return save(fig, stem)


def beta_sensitivity(table: pd.DataFrame, stem) -> list[Path]:
    from reports.tables import in_study

    d = pd.concat([in_study(table, "beta"), in_study(table, "paper_case")])
    d = d.drop_duplicates(subset=["law", "params", "ic", "scale"])
    d = d[(d["law"] == "FxNTSMC") & (d["status"] == "completed")].copy()

    def beta_of(label: str) -> float:
        for part in label.split("-"):
            if part.startswith("beta"):
                return float(part[4:])
        return 2.5

    d["beta"] = d["params"].map(beta_of)
    d["set"] = d["params"].map(lambda s: "equal-gain" if s.startswith("equal-gain") else "paper")
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.4))
    for pset, marker in (("paper", "o"), ("equal-gain", "s")):
        r = d[d["set"] == pset].sort_values("beta")
        if r.empty:
            continue
        axes[0].plot(r["beta"], _joint_rmse_norm(r), marker=marker, label=pset,
                     color=COLORS["FxNTSMC"], ls="-" if pset == "paper" else ":")
        chat = r[[c for c in r.columns if c.startswith("chattering_")]].sum(axis=1)
        axes[1].plot(r["beta"], chat, marker=marker, label=pset, color=COLORS["FxNTSMC"],
                     ls="-" if pset == "paper" else ":")
    axes[0].set_yscale("log")
    axes[0].set_ylabel("‖RMSE(e_1..e_3)‖ (rad)")
    axes[1].set_yscale("log")
    axes[1].set_ylabel("chattering, sum over joints (N m/s)")
    for ax in axes:
        ax.set_xlabel("β (the paper gives only β > 2)")
        ax.legend()
    fig.suptitle("FxNTSMC: sensitivity to β")
    return save(fig, stem)
