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
