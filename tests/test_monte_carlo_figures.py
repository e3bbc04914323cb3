"""The Monte Carlo figures render for the awkward cases: one sample, a law whose every run
diverged, joints that never settle, a law without an observer; the perturbation bins."""

from __future__ import annotations

import numpy as np
import pytest

from reports import monte_carlo as MC
from reports.monte_carlo_figures import all_figures, binned_success, perturbation_bins
from tests import mc_samples as S


def _files_ok(paths):
    assert len(paths) == 6
    for p in paths:
        assert p.is_file() and p.stat().st_size > 2000, p
        head = p.read_bytes()[:8]
        assert head.startswith(b"\x89PNG") if p.suffix == ".png" else b"<?xml" in head


def test_one_sample(tmp_path):
    df = MC.samples_frame(S.write_study(tmp_path, n=1))
    _files_ok(all_figures(df, "paper", tmp_path / "figs"))


def test_a_law_that_always_diverged_and_joints_that_never_settle(tmp_path):
    special = {("NFTSMC1", i): {"status": "diverged"} for i in range(8)}
    special.update({("FxNTSMC", i): {"never": (1, 2, 3)} for i in range(8)})
    df = MC.samples_frame(S.write_study(tmp_path, n=8, special=special))
    _files_ok(all_figures(df, "paper", tmp_path / "figs"))
    svg = (tmp_path / "figs/distributions_paper.svg").read_text()
    assert "never settled" in svg and "8 of 8" in svg and "diverged" in svg


def test_a_law_that_never_succeeds_and_one_that_always_does(tmp_path):
    """Rates of exactly 0 and 1: their Wilson intervals end at 0 and 1 exactly (a rounding
    error there once made a negative error bar and stopped the figure)."""
    for n in range(1, 60):
        assert MC.wilson(0, n)[0] == 0.0 and MC.wilson(n, n)[1] == 1.0
    special = {("FxNTSMC", i): {"never": (1,)} for i in range(10)}
    df = MC.samples_frame(S.write_study(tmp_path, n=10, special=special))
    _files_ok(all_figures(df, "paper", tmp_path / "figs"))


def test_the_bins_hold_equal_counts_and_every_sample():
    sizes = np.random.default_rng(2).uniform(0, 1, size=60)
    edges = perturbation_bins(sizes)
    assert len(edges) == 7 and edges[0] == sizes.min() and edges[-1] == sizes.max()
    counts = np.histogram(sizes, edges)[0]
    assert counts.sum() == 60 and counts.min() >= 9
    assert len(perturbation_bins(sizes[:7])) == 2  # fewer than 10 samples: one bin
    assert len(perturbation_bins([0.3])) == 2


def test_binned_success_counts(tmp_path):
    special = {("FxNTSMC", i): {"status": "diverged"} for i in (0, 1, 2)}
    df = MC.samples_frame(S.write_study(tmp_path, n=20, laws=("FxNTSMC",), special=special))
    pts = binned_success(df, perturbation_bins(df["perturbation_size"]))
    assert sum(p[4] for p in pts) == 20
    assert sum(round(p[1] * p[4]) for p in pts) == 17
    for _, rate, lo, hi, n in pts:
        assert (lo, hi) == pytest.approx(MC.wilson(round(rate * n), n)) and lo <= rate <= hi


# --- what the figures show (issue 25, item 7), on the drawn matplotlib objects ------------

@pytest.fixture
def drawn(monkeypatch):
    """The figures as drawn, instead of written: save() keeps the Figure object."""
    from reports import monte_carlo_figures as MF

    figs = []
    monkeypatch.setattr(MF, "save", lambda fig, stem: figs.append(fig) or [])
    yield figs
    import matplotlib.pyplot as plt

    for f in figs:
        plt.close(f)


def _strip_titles(fig) -> list[str]:
    return [ax.get_title(loc="left") for ax in fig.axes if ax.get_visible() and ax.axison]


def test_every_run_settled_and_none_diverged_no_empty_strips(tmp_path, drawn):
    """An all-settled, none-diverged study: no "runs without a value" strip at all (a strip
    that says nothing is left out), two panels only, and the median of all runs (the
    table's) drawn as a diamond equal to the summary's median."""
    from reports.monte_carlo_figures import distributions, rmse_vs_parameter

    df = MC.samples_frame(S.write_study(tmp_path, n=8))
    distributions(df, "paper", "x")
    fig = drawn[-1]
    assert len(fig.axes) == 2
    assert not any("without a value" in t for t in _strip_titles(fig))
    summary = MC.summary_frame(df, resamples=50)
    settle = fig.axes[1]
    diamonds = [c.get_offsets()[0][1] for c in settle.collections
                if len(c.get_offsets()) == 1]
    want = sorted(summary.loc[summary["params"] == "paper", "settle_s_max_median"])
    assert sorted(diamonds) == pytest.approx(want)
    rmse_vs_parameter(df, "paper", "y")
    assert len(drawn[-1].axes) == 3  # one panel per law, no diverged strip above them


def test_unsettled_runs_are_counted_and_an_infinite_median_is_said(tmp_path, drawn):
    """5 of 8 FxNTSMC runs never settle: the summary's median is ∞; the figure says
    "median ∞", counts "5 of 8 (62 %)" in the strip and "3 of 8 with a value" under the
    law, instead of a box whose median looks like the table's."""
    from reports.monte_carlo_figures import distributions

    special = {("FxNTSMC", i): {"never": (2,)} for i in range(5)}
    df = MC.samples_frame(S.write_study(tmp_path, n=8, special=special))
    summary = MC.summary_frame(df, resamples=50)
    fx = summary[(summary["law"] == "FxNTSMC") & (summary["params"] == "paper")].iloc[0]
    assert fx["settle_s_max_median"] == np.inf
    distributions(df, "paper", "x")
    fig = drawn[-1]
    texts = [t.get_text() for ax in fig.axes for t in ax.texts]
    assert "median ∞" in texts and "5 of 8 (62 %)" in texts
    ticks = [t.get_text() for t in fig.axes[-1].get_xticklabels()]
    assert "FxNTSMC\n3 of 8\nwith a value" in ticks


def test_rmse_axis_is_linear_over_a_small_span_and_log_over_decades():
    from reports.monte_carlo_figures import use_log_axis

    assert not use_log_axis([1.00e-4, 1.06e-4, 1.03e-4])  # a 6 % range
    assert use_log_axis([1e-6, 3e-5, 2e-4])
    assert not use_log_axis([np.nan, 2e-4])


def test_success_points_have_wilson_intervals_counts_and_no_trend_lines(tmp_path, drawn):
    """Five FxNTSMC samples, three succeed (two never settle): one bin whose error bar is
    Wilson's 95 % interval of 3/5, computed by hand: p = 0.6, z = 1.95996,
    centre (p + z²/2n) / (1 + z²/n) = 0.55655, half-width
    z √(p(1-p)/n + z²/4n²) / (1 + z²/n) = 0.32583, so [0.23072, 0.88238]."""
    from reports.monte_carlo_figures import SIZE_DEFINITION, success_vs_perturbation

    special = {("FxNTSMC", i): {"never": (1,)} for i in (0, 1)}
    df = MC.samples_frame(S.write_study(tmp_path, n=5, laws=("FxNTSMC",), special=special))
    success_vs_perturbation(df, "paper", "x")
    ax = drawn[-1].axes[0]
    data_lines = [ln for ln in ax.get_lines() if len(ln.get_xdata()) and ln.get_marker()
                  not in (None, "None", "", "_")]
    assert data_lines and all(ln.get_linestyle() == "None" for ln in data_lines)
    segments = [s for c in ax.collections for s in c.get_segments()]
    lo, hi = segments[0][:, 1].min(), segments[0][:, 1].max()
    assert (lo, hi) == pytest.approx((0.23072, 0.88238), abs=2e-5)
    assert "n = 5" in [t.get_text() for t in ax.texts]
    assert SIZE_DEFINITION.split(":")[0] in ax.get_xlabel()


def test_bins_count_robots_not_runs(tmp_path, drawn):
    """12 robots under three laws are 36 runs but 12 robots: two bins of six, not six bins
    of two robots each (the bins' rule asks for 5 samples per bin)."""
    from reports.monte_carlo_figures import success_vs_perturbation

    df = MC.samples_frame(S.write_study(tmp_path, n=12))
    success_vs_perturbation(df, "paper", "x")
    counts = sorted({t.get_text() for t in drawn[-1].axes[0].texts})
    assert counts == ["n = 6"]


def test_distributions_tick_labels_apart_and_every_law_in_the_legend(tmp_path, drawn):
    """30 runs per law, FxNTSMC and CTC never settling (NEWUSER_FINDINGS item 15): the
    counts under the laws' names do not run into each other, and the legend names every
    law drawn, also those without a point in the settling panel."""
    from reports.monte_carlo_figures import distributions

    special = {(law, i): {"never": (2,), **({"level": 0.04} if law == "CTC" else {})}
               for law in ("FxNTSMC", "CTC") for i in range(30)}
    df = MC.samples_frame(S.write_study(tmp_path, n=30, laws=("NFTSMC1", "NFTSMC2",
                                                              "FxNTSMC", "CTC"),
                                        special=special))
    distributions(df, "paper", "x")
    fig = drawn[-1]
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    for ax in fig.axes[-2:]:
        boxes = [t.get_window_extent(renderer) for t in ax.get_xticklabels() if t.get_text()]
        assert len(boxes) == 4
        for a, b in zip(boxes[:-1], boxes[1:], strict=True):
            assert a.x1 < b.x0, (a, b)
    (legend,) = fig.legends
    labels = [t.get_text() for t in legend.get_texts()]
    assert {"NFTSMC1", "NFTSMC2", "FxNTSMC", "CTC"} <= set(labels), labels
