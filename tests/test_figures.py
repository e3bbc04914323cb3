"""The figures' design rules, checked on the matplotlib objects drawn from synthetic runs:
|e| on a log axis with a data-chosen range, legends off the data, NFTSMC1 and NFTSMC2 told
apart by line style, equal-gain figures titled as such, whole-run torques as envelope and
mean, never-settled runs in a labelled row of their own."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from matplotlib.collections import PolyCollection

from reports import figures as F
from reports import sweep_figures as SF

T = np.arange(0, 20.0, 1e-3)


def _frames(law: str, err: float, seed: int) -> dict[str, pd.DataFrame]:
    """One run: errors that decay to a noise floor of `err` rad, a chattering torque."""
    rng = np.random.default_rng(seed)
    decay = np.exp(-3 * T)[:, None] * np.array([1.3, 0.9, 0.6])
    e = decay + err * rng.standard_normal((len(T), 3))
    e[5000] = 0.0  # an exact zero crossing must not stretch the log axis
    q_d = np.column_stack([np.sin(T), np.cos(T), 0.5 * np.sin(2 * T)])
    q = q_d + e
    tau = 50 + 40 * np.sign(np.sin(2 * np.pi * 450 * T + seed))[:, None] * np.ones(3)

    def df(**cols):
        out = {"t": T}
        for name, a in cols.items():
            out.update({f"{name}[{i + 1}]": a[:, i] for i in range(a.shape[1])})
        return pd.DataFrame(out)

    return {"/joint_state": df(q=q, dq=np.zeros_like(q)), "/reference": df(q_d=q_d),
            "/ee": df(x=q, x_d=q_d), "/control": df(tau=tau)}


RUNS = {"FxNTSMC": _frames("FxNTSMC", 2e-5, 1), "NFTSMC1": _frames("NFTSMC1", 1e-4, 2),
        "NFTSMC2": _frames("NFTSMC2", 1e-4, 3)}


@pytest.fixture
def drawn(monkeypatch):
    """The figures as drawn, instead of written: save() keeps the Figure object."""
    figs = []
    monkeypatch.setattr(F, "save", lambda fig, stem: figs.append(fig) or [])
    monkeypatch.setattr(SF, "save", lambda fig, stem: figs.append(fig) or [])
    yield figs
    import matplotlib.pyplot as plt

    for f in figs:
        plt.close(f)


def test_log_floor_follows_the_data():
    noise = 1e-5 * np.ones(1000)
    noise[3] = 0.0
    floor = F.log_floor([noise, 1e-3 * np.ones(10)])
    assert 1e-7 < floor < 1e-5  # below the noise, far above an exact zero's 0
    assert F.log_floor([np.zeros(3)]) > 0


@pytest.mark.parametrize("draw", [F.fig6_cartesian_errors, F.fig7_joint_errors])
def test_error_panels_are_abs_on_a_log_axis_with_a_data_range(drawn, draw):
    draw(RUNS, "x", pset="paper")
    fig = drawn[0]
    right = [ax for ax in fig.axes if ax.get_yscale() == "log"]
    assert len(right) == 3
    for ax in right:
        lo, hi = ax.get_ylim()
        assert 1e-7 < lo < 2e-5 and hi > 3e-3  # the noise (2e-5) and e(2 s) = 1.3 exp(-6)
        for line in ax.get_lines():
            assert np.all(line.get_ydata() >= 0)  # |e|
    assert not any(ax.get_yscale() == "symlog" for ax in fig.axes)


@pytest.mark.parametrize("draw", [F.fig5_path3d, F.fig6_cartesian_errors,
                                  F.fig7_joint_errors, F.fig8_torques])
def test_baselines_differ_in_line_style_and_legends_are_off_the_data(drawn, draw):
    draw(RUNS, "x")
    fig = drawn[0]
    assert all(ax.get_legend() is None for ax in fig.axes)
    assert len(fig.legends) == 1
    labels = [t.get_text().split(":")[0] for t in fig.legends[0].get_texts()]
    assert {"FxNTSMC", "NFTSMC1", "NFTSMC2"} <= set(labels)
    styles = {}
    for line in fig.axes[0].get_lines():
        styles.setdefault(line.get_label().split(":")[0], set()).add(str(line.get_linestyle()))
    assert styles["NFTSMC1"] != styles["NFTSMC2"]


@pytest.mark.parametrize("draw", [F.fig5_path3d, F.fig6_cartesian_errors,
                                  F.fig7_joint_errors, F.fig8_torques])
def test_equal_gain_figures_say_so_in_the_title(drawn, draw):
    draw(RUNS, "a", pset="paper")
    draw(RUNS, "b", pset="equal-gain")
    paper, equal = (f.get_suptitle() for f in drawn)
    assert "equal-gain" in equal and "B = 13.1" in equal
    assert "equal-gain" not in paper and "paper gains" in paper


def test_whole_run_torques_are_an_envelope_and_a_mean(drawn):
    F.fig8_torques(RUNS, "x")
    whole = drawn[0].axes[0]
    bands = [c for c in whole.collections if isinstance(c, PolyCollection)]
    assert len(bands) == 3  # one min-max band per law
    for line in whole.get_lines():
        assert len(line.get_xdata()) == len(T) // 100  # 100 ms windows, not 20 000 samples
    means = [ln for ln in whole.get_lines() if not ln.get_label().startswith("_")]
    assert len(means) == 3
    for line in means:
        assert np.allclose(line.get_ydata()[10:], 50, atol=5)  # mean of 50 +- 40 switching
    t, lo, mean, hi = F.envelope(T, RUNS["NFTSMC1"]["/control"]["tau[1]"].to_numpy())
    assert np.allclose(lo, 10) and np.allclose(hi, 90) and np.all((lo <= mean) & (mean <= hi))


def _ic_table():
    rows = []
    for law, pset, times in (("FxNTSMC", "paper", [math.nan] * 4),
                             ("FxNTSMC", "equal-gain", [1.2, 1.5, 1.6, 1.6]),
                             ("NFTSMC1", "paper", [0.5, 0.7, math.nan, 0.9])):
        for e0, ts in zip((0.3, 0.8, 1.5, 4.0), times, strict=True):
            rows.append({"law": law, "params": pset, "param_set": pset, "ic": f"e{e0}",
                         "status": "completed", "initial_error_norm": e0,
                         "settle_s_1": ts, "settle_s_2": ts / 2, "settle_s_3": ts / 3,
                         "sliding_bound_s": 1.87 if law == "FxNTSMC" else math.nan})
    return pd.DataFrame(rows)


def test_never_settled_is_a_labelled_row_of_its_own(drawn):
    SF.settle_vs_initial_error(_ic_table(), "x")
    fig = drawn[0]
    strip, main = fig.axes
    rows = [t.get_text() for t in strip.get_yticklabels()]
    assert rows == ["FxNTSMC (paper)", "NFTSMC1 (paper)"]
    never = [c.get_offsets() for c in strip.collections if len(c.get_offsets())]
    assert sorted(len(o) for o in never) == [1, 4]
    # the time axis holds settling times only: nothing drawn past the slowest run
    ys = np.concatenate([np.asarray(c.get_offsets())[:, 1] for c in main.collections
                         if len(c.get_offsets())])
    assert ys.max() == pytest.approx(1.6) and main.get_ylim()[1] < 2.5
    assert any("Eq. 23" in t.get_text() for t in main.texts)


# --- what the figures show (issue 25, item 7) ----------------------------------------------

def _observer_frames(seed=4):
    """A FxNTSMC run whose estimates are the truth plus a known error."""
    rng = np.random.default_rng(seed)
    base = _frames("FxNTSMC", 2e-5, seed)
    dq = np.column_stack([np.cos(T), -np.sin(T), np.cos(2 * T)])
    delta = 5 * np.column_stack([np.sin(3 * T), np.cos(T), np.sin(T)])
    v2 = dq + 1e-3 * rng.standard_normal(dq.shape)
    dh = delta + 0.05 * rng.standard_normal(delta.shape)
    cols = lambda name, a: {f"{name}[{i + 1}]": a[:, i] for i in range(3)}  # noqa: E731
    base["/joint_state"] = pd.DataFrame({"t": T, **cols("q", base["/joint_state"][
        ["q[1]", "q[2]", "q[3]"]].to_numpy()), **cols("dq", dq)})
    base["/uncertainty"] = pd.DataFrame({"t": T, **cols("delta", delta)})
    base["/observer"] = pd.DataFrame({"t": T, **cols("v2_hat", v2), **cols("delta_hat", dh)})
    return base, dq, v2, delta, dh


@pytest.mark.parametrize("which", ["fig3", "fig4"])
def test_observer_figures_have_an_error_panel_below_each_joint(drawn, monkeypatch, which):
    """Below each joint's overlay: estimate − true per 50 ms window, with its RMS over
    Table 4's window in the panel's title (the overlay alone hides the error)."""
    from reports import observer_figures as OF

    monkeypatch.setattr(OF, "save", lambda fig, stem: drawn.append(fig) or [])
    frames, dq, v2, delta, dh = _observer_frames()
    (OF.fig3_velocity if which == "fig3" else OF.fig4_uncertainty)(frames, "x")
    fig = drawn[-1]
    assert len(fig.axes) == 6
    err = (v2 - dq) if which == "fig3" else (dh - delta)
    win = (T >= 2.0) & (T <= 20.0)
    for i in range(3):
        panel = fig.axes[2 * i + 1]
        line = panel.get_lines()[0]
        tb, lo, mean, hi = F.envelope(T, err[:, i], 0.05)
        assert np.array_equal(line.get_ydata(), mean)  # the error's own samples, per 50 ms
        assert np.allclose(mean, err[: len(tb) * 50, i].reshape(-1, 50).mean(axis=1))
        rms = float(np.sqrt(np.mean(err[win, i] ** 2)))
        # the window as the captions and Table 4 give it (the last sample, 19.999 s, is the
        # start of the step that ends at 20 s), the RMS in the tables' format (0.0430)
        from reports.numbers import fmt_number

        assert f"RMS over [2, 20] s = {fmt_number(rms)} " in panel.get_title(loc="left")
        lo, hi = panel.get_ylim()
        assert hi - lo < 20 * rms  # the error's own scale, not the signal's


def test_torque_range_ignores_the_spike_and_says_so(drawn):
    """A -1500 N m spike in the first milliseconds: the y range stays on the 0.5-99.5 %
    percentiles and the panel names what it clipped."""
    runs = {law: {k: v.copy() for k, v in f.items()} for law, f in RUNS.items()}
    runs["NFTSMC1"]["/control"].loc[3, "tau[2]"] = -1500.0
    F.fig8_torques(runs, "x")
    ax = drawn[0].axes[2]  # joint 2, whole run
    lo, hi = ax.get_ylim()
    assert lo > -100 and hi < 150
    notes = " ".join(t.get_text() for t in ax.texts)
    assert "clipped: min -1500 N m (NFTSMC1, t = 0.003 s)" in notes
    assert not drawn[0].axes[0].texts  # joint 1 has no spike: nothing said


def test_torque_legend_gives_the_metrics_chattering(drawn):
    """The legend's chattering is `fxsmc metrics`' chattering, summed over the joints."""
    from reports.metrics import compute_metrics
    from reports.tables import fmt_number

    F.fig8_torques(RUNS, "x")
    labels = [t.get_text() for t in drawn[0].legends[0].get_texts()]
    for law, frames in RUNS.items():
        m = compute_metrics(frames, {"law": law}, {"status": "completed"})
        want = f"{law}: chattering {fmt_number(sum(m['chattering']))} N m/s"
        assert want in labels, (want, labels)


def test_abs_error_panels_are_windowed_not_sample_by_sample(drawn):
    """The |e| panels draw a 50 ms RMS per law (360 windows over 2-20 s, not 18 000
    samples) with the proposed law lowest, so its chattering band leaves the baselines
    visible."""
    F.fig7_joint_errors(RUNS, "x")
    right = [ax for ax in drawn[0].axes if ax.get_yscale() == "log"][0]
    lines = {ln.get_label(): ln for ln in right.get_lines()}
    assert all(len(ln.get_xdata()) == 360 for ln in lines.values())
    assert lines["FxNTSMC"].get_zorder() < min(lines[k].get_zorder()
                                               for k in ("NFTSMC1", "NFTSMC2"))
    t, lo, rms, hi = F.abs_envelope(T, RUNS["NFTSMC1"]["/control"]["tau[1]"].to_numpy() - 50)
    assert np.allclose(rms, 40) and np.allclose(lo, 40) and np.allclose(hi, 40)


def test_path_figure_tells_the_laws_and_the_start_apart(drawn):
    F.fig5_path3d(RUNS, "x")  # noisy starts: one start marker per law, in the legend
    labels = [t.get_text() for t in drawn[0].legends[0].get_texts()]
    assert {"start, FxNTSMC", "start, NFTSMC1", "start, NFTSMC2"} <= set(labels)
    same = {law: {k: v.copy() for k, v in f.items()} for law, f in RUNS.items()}
    for f in same.values():  # the paper case: every law starts at p(0)
        f["/ee"].iloc[0] = RUNS["FxNTSMC"]["/ee"].iloc[0]
    F.fig5_path3d(same, "y")
    fig = drawn[1]
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "start p(0), all 3 laws" in labels and "start, NFTSMC1" not in labels
    lines = {ln.get_label(): ln for ln in fig.axes[0].get_lines()}
    assert len({lines[k].get_marker() for k in ("FxNTSMC", "NFTSMC1", "NFTSMC2")}) == 3
    assert lines["NFTSMC1"].get_linewidth() > 1.5 * lines["NFTSMC2"].get_linewidth()


def test_print_resolution(tmp_path):
    """figures: {dpi: 300} makes the PNG 300/110 times as many pixels wide; a bad value is
    refused with one line naming it."""
    import matplotlib.pyplot as plt
    from PIL import Image

    sizes = {}
    try:
        for dpi in (None, 300):
            F.configure({"figures": {"dpi": dpi}} if dpi else {})
            fig, ax = plt.subplots(figsize=(4, 2))
            ax.plot([0, 1])
            png = F.save(fig, tmp_path / f"d{dpi}")[0]
            with Image.open(png) as im:
                sizes[dpi] = im.size[0]
        assert sizes[300] / sizes[None] == pytest.approx(300 / 110, rel=0.03)
        for bad in (0, 20000, 2.5, "300", True):
            with pytest.raises(ValueError, match=f"figures.dpi: {bad!r} is not"):
                F.set_dpi(bad)
    finally:
        F.set_dpi(None)


def test_a_short_run_zooms_into_its_own_end(drawn):
    """A 2.5 s run (the smoke workflow's) has no 5.0-5.1 s: the zoom shows its last 100 ms
    instead of an empty panel."""
    short = {law: {k: v[v["t"] <= 2.5].reset_index(drop=True) for k, v in f.items()}
             for law, f in RUNS.items()}
    F.fig8_torques(short, "x")
    zoom = drawn[0].axes[1]
    assert all(len(ln.get_xdata()) > 50 for ln in zoom.get_lines())
    assert "zoom 2.4-2.5 s" in zoom.get_title()


def _svg_size_pt(path) -> tuple[float, float]:
    import re

    head = path.read_text()[:2000]
    w, h = re.search(r'<svg[^>]*width="([\d.]+)pt" height="([\d.]+)pt"', head).groups()
    return float(w), float(h)


@pytest.mark.parametrize("draw", ["fig3", "fig6", "fig8", "settle"])
def test_the_png_is_matplotlibs_and_the_svg_has_its_layout(tmp_path, monkeypatch, draw):
    """save(): the PNG byte for byte what savefig(bbox_inches="tight") writes of the same
    figure; the SVG the PNG's figure, laid out and cropped once: its size in points is the
    PNG's in pixels x 72 / dpi (within a pixel's rounding), which the SVG's own layout at
    72 dpi missed by up to 13 pt."""
    import io

    import matplotlib.pyplot as plt
    from PIL import Image

    from reports import observer_figures as OF

    # OF bound save at import, which may have been under another test's `drawn`
    monkeypatch.setattr(OF, "save", F.save)
    obs = _observer_frames()[0]
    figure = {"fig3": lambda stem: OF.fig3_velocity(obs, stem),
              "fig6": lambda stem: F.fig6_cartesian_errors(RUNS, stem),
              "fig8": lambda stem: F.fig8_torques(RUNS, stem),
              "settle": lambda stem: SF.settle_vs_initial_error(_ic_table(), stem)}[draw]
    png, svg = figure(tmp_path / draw)
    kept = []
    for module in (F, OF, SF):
        monkeypatch.setattr(module, "save", lambda fig, stem: kept.append(fig) or [])
    figure(tmp_path / "again")
    buf = io.BytesIO()
    kept[0].savefig(buf, format="png", bbox_inches="tight", metadata={"Software": None})
    plt.close(kept[0])
    assert png.read_bytes() == buf.getvalue()
    with Image.open(png) as im:
        w_px, h_px = im.size
    w_pt, h_pt = _svg_size_pt(svg)
    px = 72 / plt.rcParams["savefig.dpi"]
    assert abs(w_pt - w_px * px) <= px and abs(h_pt - h_px * px) <= px, (w_pt, w_px * px)
