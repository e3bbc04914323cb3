"""monte_carlo.csv and its summary from synthetic sample files (diverged runs, joints that
never settle, laws without an observer, a single sample), each number checked against a
computation of its own."""

from __future__ import annotations

import json
import math
import random
import statistics

import numpy as np
import pandas as pd
import pytest

from reports import monte_carlo as MC
from reports.monte_carlo_summary_steps import mc_figures_step, mc_summary_step, mc_table_step
from tests import mc_samples as S

SPECIAL = {("NFTSMC1", 3): {"status": "diverged"}, ("NFTSMC2", 5): {"never": (2,)},
           ("FxNTSMC", 7): {"never": (1, 3)}}


@pytest.fixture
def study(tmp_path):
    return S.write_study(tmp_path, n=12, special=SPECIAL)


def _expected_row(s: dict) -> dict:
    """What one sample file should become, written out key by key."""
    m = s["metrics"]
    done = m["status"] == "completed"
    row = {"law": s["law"], "params": s["params"], "sample": s["sample"], "seed": s["seed"],
           "status": m["status"], "perturbation_size": s["perturbation_size"]}
    row.update({f"drawn_{k}": v for k, v in s["drawn"].items()})
    for j in (1, 2, 3):
        row[f"rmse_e{j}"] = m[f"rmse_e{j}"]
        for key in ("settle_s", "peak_tau", "chattering", "observer_rmse"):
            row[f"{key}_{j}"] = m[key][j - 1] if m[key] is not None else None
    row["rmse_joint_max"] = max(m[f"rmse_e{j}"] for j in (1, 2, 3)) if done else None
    settle = m["settle_s"]
    row["settle_s_max"] = (max(settle) if done and None not in settle else None)
    row["success"] = done and None not in settle
    row["observer_rmse_max"] = max(m["observer_rmse"]) if m["observer_rmse"] else None
    return row


def _same(a, b) -> bool:
    if b is None:
        return isinstance(a, float) and math.isnan(a)
    if isinstance(b, float):
        return a == pytest.approx(b, rel=1e-12)
    return a == b


def test_one_row_per_sample_with_its_drawn_values_and_metrics(study, tmp_path):
    csv = tmp_path / "results/tables/monte_carlo.csv"
    shuffled = list(study)
    random.Random(1).shuffle(shuffled)
    MC.write_samples_table(shuffled, csv)
    df = pd.read_csv(csv)
    assert len(df) == 36
    assert list(df[["law", "params", "sample"]].itertuples(index=False, name=None)) == sorted(
        (law, "paper", i) for law in S.LAWS for i in range(12))
    assert list(df.columns[:6]) == ["law", "params", "sample", "seed", "uncertainty_scale",
                                    "perturbation_size"]
    assert [c for c in df.columns if c.startswith("drawn_")] == [
        "drawn_ic_offset_rad_1", "drawn_mass_rel_1", "drawn_mass_rel_2", "drawn_payload_kg"]
    bad = []
    for path in study:
        s = json.loads(path.read_text())
        r = df[(df["law"] == s["law"]) & (df["sample"] == s["sample"])].iloc[0]
        for key, want in _expected_row(s).items():
            if not _same(r[key], want):
                bad.append((s["law"], s["sample"], key, r[key], want))
    assert not bad, bad[:5]
    # the special cases, named: a diverged run has no metrics, a never-settled joint no time
    div = df[(df["law"] == "NFTSMC1") & (df["sample"] == 3)].iloc[0]
    assert div["status"] == "diverged" and "max_velocity" in div["reason"]
    assert math.isnan(div["rmse_e1"]) and not div["success"]
    assert df[df["law"] != "FxNTSMC"]["observer_rmse_1"].isna().all()
    assert not {"settle_s", "observer_rmse", "window_s"} & set(df.columns)


def test_the_table_reads_back_every_float_exactly(study, tmp_path):
    csv = tmp_path / "mc.csv"
    df = MC.write_samples_table(study, csv)
    back = MC.read_samples_table(csv)
    floats = [c for c in df.columns if df[c].dtype == float]
    assert floats and all(np.array_equal(df[c].to_numpy(), back[c].to_numpy(), equal_nan=True)
                          for c in floats)


def test_the_same_files_give_the_same_bytes(study, tmp_path):
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    MC.write_samples_table(study, a)
    MC.write_samples_table(list(reversed(study)), b)
    assert a.read_bytes() == b.read_bytes()
    sa, sb = tmp_path / "sa.csv", tmp_path / "sb.csv"
    MC.write_summary(a, sa, tmp_path / "sa.md")
    MC.write_summary(b, sb, tmp_path / "sb.md")
    assert sa.read_bytes() == sb.read_bytes()


def _wilson_by_hand(k, n, z=1.959963984540054):
    p = k / n
    root = z * math.sqrt(z * z + 4 * n * p * (1 - p))
    return ((2 * n * p + z * z - root) / (2 * (n + z * z)),
            (2 * n * p + z * z + root) / (2 * (n + z * z)))


def test_summary_against_an_independent_computation(study):
    df = MC.samples_frame(study)
    summary = MC.summary_frame(df)
    assert list(summary["law"]) == sorted(S.LAWS)
    for law in S.LAWS:
        r = summary[summary["law"] == law].iloc[0]
        samples = [json.loads(p.read_text()) for p in study if f"/{law}/" in p.as_posix()]
        ok = [s["metrics"]["status"] == "completed" and None not in s["metrics"]["settle_s"]
              for s in samples]
        assert (r["n"], r["n_success"]) == (12, sum(ok))
        assert r["success_rate"] == sum(ok) / 12
        assert (r["success_lo"], r["success_hi"]) == pytest.approx(_wilson_by_hand(sum(ok), 12))
        rm = [max(s["metrics"][f"rmse_e{j}"] for j in (1, 2, 3))
              if s["metrics"]["status"] == "completed" else math.inf for s in samples]
        assert r["rmse_joint_max_median"] == pytest.approx(statistics.median(rm))
        finite = [v for v in rm if math.isfinite(v)]
        if len(finite) == len(rm):
            assert r["rmse_joint_max_p05"] == pytest.approx(np.percentile(finite, 5))
            assert r["rmse_joint_max_p95"] == pytest.approx(np.percentile(finite, 95))
        else:  # the diverged run is the largest value: the top of the range is +inf
            assert r["rmse_joint_max_p95"] == math.inf
        assert r["rmse_joint_max_ci_lo"] <= r["rmse_joint_max_median"] <= r["rmse_joint_max_ci_hi"]
        st = [max(s["metrics"]["settle_s"]) if ok_ else math.inf
              for s, ok_ in zip(samples, ok, strict=True)]
        assert r["settle_s_max_median"] == pytest.approx(statistics.median(st))
        chat = [sum(s["metrics"]["chattering"]) for s in samples
                if s["metrics"]["status"] == "completed"]
        assert r["chattering_sum_n"] == len(chat)
        assert r["chattering_sum_median"] == pytest.approx(statistics.median(chat))
    nobs = summary[summary["law"] == "NFTSMC1"].iloc[0]
    assert nobs["observer_rmse_max_n"] == 0 and math.isnan(nobs["observer_rmse_max_median"])


@pytest.mark.parametrize("q", [0.0, 0.05, 0.25, 0.5, 0.9, 0.95, 1.0])
def test_quantile_is_numpys_on_finite_values_and_keeps_inf(q):
    v = np.random.default_rng(3).lognormal(size=17)
    assert MC.quantile(v, q) == pytest.approx(np.percentile(v, 100 * q), rel=1e-14)
    with_inf = np.append(v, [np.inf, np.inf])
    expect = np.percentile(np.append(v, [1e300, 1e300]), 100 * q)
    got = MC.quantile(with_inf, q)
    assert got == math.inf if expect > 1e299 else got == pytest.approx(expect)


def test_bootstrap_is_deterministic_and_of_the_right_width(monkeypatch):
    v = np.random.default_rng(7).normal(10.0, 2.0, size=400)
    a = MC.bootstrap_median_ci(v, MC.group_rng("FxNTSMC", "paper"))
    b = MC.bootstrap_median_ci(v, MC.group_rng("FxNTSMC", "paper"))
    c = MC.bootstrap_median_ci(v, MC.group_rng("NFTSMC1", "paper"))
    assert a == b and a != c
    assert a[0] < np.median(v) < a[1]
    # drawn in blocks (bounded memory): the same numbers as drawn at once
    rng = MC.group_rng("FxNTSMC", "paper")
    meds = np.median(v[rng.integers(0, v.size, size=(MC.BOOT_RESAMPLES, v.size))], axis=1)
    assert a == (MC.quantile(meds, 0.025), MC.quantile(meds, 0.975))
    monkeypatch.setattr(MC, "_BLOCK_VALUES", 3 * v.size + 1)
    assert MC.bootstrap_median_ci(v, MC.group_rng("FxNTSMC", "paper")) == a
    # large-sample theory: the median's standard error is sqrt(pi/2) sigma / sqrt(n); over
    # 40 data sets the mean width matches it and the true median 10 is mostly covered
    width = 2 * 1.96 * math.sqrt(math.pi / 2) * 2.0 / math.sqrt(400)
    cis = [MC.bootstrap_median_ci(np.random.default_rng(s).normal(10.0, 2.0, size=400),
                                  np.random.default_rng(1000 + s)) for s in range(40)]
    assert np.mean([hi - lo for lo, hi in cis]) == pytest.approx(width, rel=0.1)
    assert sum(lo < 10.0 < hi for lo, hi in cis) >= 34
    assert MC.bootstrap_median_ci([3.0] * 5, MC.group_rng("x", "y")) == (3.0, 3.0)


def test_a_groups_interval_does_not_depend_on_the_other_groups(study):
    full = MC.summary_frame(MC.samples_frame(study))
    alone = MC.summary_frame(MC.samples_frame([p for p in study if "/FxNTSMC/" in str(p)]))
    cols = [c for c in full.columns if c.endswith(("_ci_lo", "_ci_hi"))]
    assert full[full["law"] == "FxNTSMC"][cols].reset_index(drop=True).equals(alone[cols])


def test_a_single_sample(tmp_path):
    paths = S.write_study(tmp_path, n=1, laws=("NFTSMC2",))
    df = MC.samples_frame(paths)
    r = MC.summary_frame(df).iloc[0]
    v = df["rmse_joint_max"].iloc[0]
    assert r["n"] == 1 and r["success_rate"] == 1.0
    assert r["rmse_joint_max_median"] == r["rmse_joint_max_p05"] == r["rmse_joint_max_ci_hi"] == v
    assert "| NFTSMC2 | paper | 1 |" in MC.summary_markdown(MC.summary_frame(df))


def test_steps_write_the_tables_and_figures(study, tmp_path):
    tables, log = tmp_path / "results/tables", tmp_path / "results/logs/mc.log"
    mc_table_step([str(p) for p in study], str(tables / "monte_carlo.csv"), str(log))
    mc_summary_step(str(tables / "monte_carlo.csv"), str(tables / "monte_carlo_summary.csv"),
                    str(tables / "monte_carlo_summary.md"), str(log))
    md = (tables / "monte_carlo_summary.md").read_text()
    assert MC.SUCCESS_RULE in md and "| FxNTSMC | paper | 12 | 12 | 11 |" in md
    out = tmp_path / "results/figures/monte_carlo"
    mc_figures_step(str(tables / "monte_carlo.csv"), ["paper"], str(out), str(log))
    for name in MC.FIGURE_NAMES:
        for ext in ("png", "svg"):
            f = out / f"{name}_paper.{ext}"
            assert f.is_file() and f.stat().st_size > 2000, f
    assert "36 samples (3 laws)" in log.read_text()


@pytest.mark.parametrize("change, named", [
    (lambda s: s.pop("metrics"), "missing key 'metrics'"),
    (lambda s: s["drawn"].update(payload_kg="heavy"), "drawn 'payload_kg' is 'heavy'"),
    (lambda s: s["metrics"].update(status="unknown"), "metrics 'status' is 'unknown'"),
    (lambda s: s.update(sample="3"), "'sample' is '3', not an integer"),
])
def test_a_bad_sample_file_is_one_error_naming_it_and_nothing_is_written(
        study, tmp_path, change, named):
    s = json.loads(study[4].read_text())
    change(s)
    study[4].write_text(json.dumps(s))
    csv, log = tmp_path / "out/monte_carlo.csv", tmp_path / "mc.log"
    with pytest.raises(SystemExit) as exc:
        mc_table_step([str(p) for p in study], str(csv), str(log))
    assert str(study[4]) in str(exc.value) and named in str(exc.value)
    assert "\n" not in str(exc.value) and not csv.exists()
    assert named in log.read_text()


def test_a_sample_given_twice_is_refused(study):
    with pytest.raises(MC.MonteCarloError, match="sample 0 of FxNTSMC/paper"):
        MC.samples_frame([study[0], study[0]])


def test_figures_of_a_set_without_samples_are_refused(study, tmp_path):
    csv = tmp_path / "mc.csv"
    MC.write_samples_table(study, csv)
    with pytest.raises(SystemExit, match="no sample of the set 'equal-gain'"):
        mc_figures_step(str(csv), ["equal-gain"], str(tmp_path / "f"), str(tmp_path / "l"))
