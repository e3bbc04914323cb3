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
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert {"FxNTSMC", "NFTSMC1", "NFTSMC2"} <= set(labels)
    styles = {}
    for line in fig.axes[0].get_lines():
        styles.setdefault(line.get_label(), set()).add(str(line.get_linestyle()))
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
        assert len(line.get_xdata()) == len(T) // 100  # 100 ms means, not 20 000 samples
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
