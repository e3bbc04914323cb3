"""The implementation study read back from synthetic metrics files: its frame against the
numbers computed here, its verdict rules on both sides of each threshold, one figure per
axis with the stopped runs marked, and its report section."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from reports.claims import FAILS, HOLDS, PARTLY
from reports.implementation import implementation_frame, implementation_verdicts
from reports.implementation_figures import positions, spans_decades
from reports.implementation_steps import delay_frame, implementation_step

AXES = {"step_s": [0.0005, 0.001, 0.002, 0.005], "delay_steps": [0, 1, 2, 5],
        "noise": [[0.0, 0.0], [1e-5, 1e-3], [1e-4, 1e-2], [1e-3, 1e-1]],
        "encoder_counts": [None, 2 ** 20, 2 ** 16, 2 ** 12]}
CASES = (("FxNTSMC", "paper"), ("NFTSMC1", "paper"), ("NFTSMC2", "paper"),
         ("FxNTSMC", "equal-gain"))


def _metrics(law, pset, rmse, chat, status="completed"):
    done = status == "completed"
    m = {"law": law, "params": pset, "ic": "paper", "scale": 0.2, "status": status,
         "reason": "" if done else "|dq| = 60 rad/s exceeds max_velocity_rps",
         "rmse_ex": 1e-5 if done else None, "rmse_ey": 1e-5 if done else None,
         "rmse_ez": 1e-5 if done else None, "window_s": [2.0, 20.0] if done else None}
    for i, f in enumerate((1.0, 3.0, 2.0)):  # joint 2 the worst
        m[f"rmse_e{i + 1}"] = rmse * f if done else None
    for key, v in (("settle_s", [1.0, 1.2, 0.9]), ("peak_tau", [300.0, 120.0, 40.0]),
                   ("chattering", [chat * 0.5, chat * 0.3, chat * 0.2]),
                   ("observer_rmse", [0.04] * 3 if law == "FxNTSMC" else None)):
        m[key] = v if done else None
    return m


def write_study(root: Path, value=None) -> list[dict]:
    """The study's metrics files; value(law, pset, axis, i) -> (rmse, chattering, status)."""
    value = value or (lambda law, pset, axis, i: (
        (1e-8 if law == "FxNTSMC" else 1e-5) * 10 ** i,
        (20.0 if law == "FxNTSMC" else 3000.0) * (1 + i), "completed"))
    rows = []
    for axis, values in AXES.items():
        for i, v in enumerate(values):
            for law, pset in CASES:
                rmse, chat, status = value(law, pset, axis, i)
                label = "paper" if i == 0 else f"paper-{axis}{i}"
                path = root / "runs" / law / pset / label / "s0.2" / "metrics.json"
                path.parent.mkdir(parents=True, exist_ok=True)
                path.write_text(json.dumps(_metrics(law, pset, rmse, chat, status)))
                rows.append({"metrics": str(path), "law": law, "set": pset, "params": pset,
                             "axis": axis, "value": v})
    return rows


def test_the_frame_is_the_worst_joint_and_the_summed_chattering(tmp_path):
    rows = write_study(tmp_path)
    df = implementation_frame(rows)
    assert len(df) == len(rows) == 4 * 4 * 4
    for _, r in df.iterrows():
        m = json.loads(Path(r["path"]).read_text())
        assert r["rmse_worst"] == max(m["rmse_e1"], m["rmse_e2"], m["rmse_e3"])
        assert r["rmse_worst_joint"] == 2
        assert r["chattering"] == pytest.approx(math.fsum(m["chattering"]), rel=1e-15)
    noise = df[df["axis"] == "noise"]
    assert sorted(set(noise["value"])) == [0.0, 1e-5, 1e-4, 1e-3]
    assert sorted(set(noise["noise_dq"])) == [0.0, 1e-3, 1e-2, 1e-1]
    enc = df[(df["axis"] == "encoder_counts") & (df["case"] == "FxNTSMC, paper")]
    # no encoder first, then from fine to coarse: the effect grows down the table
    assert math.isnan(enc["value"].iloc[0]) and list(enc["value"].iloc[1:]) == [
        2 ** 20, 2 ** 16, 2 ** 12]


def _verdict(df, law, pset, axis):
    return next(v for v in implementation_verdicts(df)
                if (v.law, v.param_set, v.axis) == (law, pset, axis))


@pytest.mark.parametrize("worst_rmse, status, expected", [
    (9.9e-4, "completed", HOLDS), (1.1e-3, "completed", PARTLY), (1e-6, "diverged", FAILS)])
def test_the_robustness_rule(tmp_path, worst_rmse, status, expected):
    """The worst joint (3x joint 1 here) against the 1e-3 rad band, at the largest d."""
    def value(law, pset, axis, i):
        if axis == "delay_steps" and i == 3:
            return worst_rmse / 3.0, 100.0, status
        return 1e-7, 100.0, "completed"

    df = implementation_frame(write_study(tmp_path, value))
    assert _verdict(df, "NFTSMC1", "paper", "delay_steps").robustness == expected
    assert _verdict(df, "NFTSMC1", "paper", "noise").robustness == HOLDS


@pytest.mark.parametrize("ratio, expected", [(0.099, HOLDS), (0.101, PARTLY), (0.99, PARTLY),
                                             (1.01, FAILS)])
def test_fxntsmc_chattering_against_the_better_baseline_at_each_value(tmp_path, ratio,
                                                                        expected):
    def value(law, pset, axis, i):
        base = {"NFTSMC1": 1000.0 * (1 + i), "NFTSMC2": 800.0 * (1 + i)}
        if law == "FxNTSMC":
            # the ratio only at the coarsest encoder, far below elsewhere
            r = ratio if (axis == "encoder_counts" and i == 3) else 0.01
            return 1e-8, r * 800.0 * (1 + i), "completed"
        return 1e-5, base[law], "completed"

    df = implementation_frame(write_study(tmp_path, value))
    assert _verdict(df, "FxNTSMC", "paper", "encoder_counts").chattering == expected
    assert _verdict(df, "FxNTSMC", "paper", "delay_steps").chattering == HOLDS


def test_a_diverged_baseline_counts_as_infinite_chattering(tmp_path):
    def value(law, pset, axis, i):
        if law != "FxNTSMC" and axis == "step_s" and i == 3:
            return math.nan, math.nan, "diverged"
        return 1e-6, (10.0 if law == "FxNTSMC" else 1000.0), "completed"

    df = implementation_frame(write_study(tmp_path, value))
    v = _verdict(df, "FxNTSMC", "equal-gain", "step_s")
    assert v.chattering == HOLDS and "4 values" in v.chattering_evidence
    assert _verdict(df, "NFTSMC2", "paper", "step_s").robustness == FAILS
    assert _verdict(df, "NFTSMC2", "paper", "step_s").chattering == FAILS


@pytest.mark.parametrize("growth, expected", [(2.0, HOLDS), (2.01, PARTLY), (10.0, PARTLY),
                                              (10.5, FAILS)])
def test_a_baselines_chattering_against_its_own_centre(tmp_path, growth, expected):
    def value(law, pset, axis, i):
        return 1e-5, 500.0 * (growth if (axis == "noise" and i == 2) else 1.0), "completed"

    df = implementation_frame(write_study(tmp_path, value))
    assert _verdict(df, "NFTSMC2", "paper", "noise").chattering == expected


def test_axes_log_where_values_span_decades():
    assert spans_decades([0.5, 1, 2, 5]) and not spans_decades([1, 2, 5])
    x, spec = positions("step_s", [0.0005, 0.001, 0.002, 0.005])
    assert spec["scale"] == "log" and list(x) == pytest.approx([0.5, 1, 2, 5])
    x, spec = positions("delay_steps", [0, 1, 2, 5])
    assert spec["scale"] == "linear"
    x, spec = positions("noise", [0.0, 1e-5, 1e-4, 1e-3])
    # no noise: one decade left of the smallest sigma, labelled 0
    assert spec["scale"] == "log" and x[0] == pytest.approx(1e-6) and spec["labels"][0] == "0"
    x, spec = positions("encoder_counts", [math.nan, 2 ** 20, 2 ** 16, 2 ** 12])
    assert list(x) == [24, 20, 16, 12] and spec["labels"][0] == "none" and spec["invert"]


def test_one_figure_per_axis_with_the_stopped_runs_marked(tmp_path, monkeypatch):
    def value(law, pset, axis, i):
        stop = law == "NFTSMC1" and axis == "delay_steps" and i >= 2
        return 1e-6 * (1 + i), 100.0 * (1 + i), "diverged" if stop else "completed"

    rows = write_study(tmp_path / "m", value)
    import reports.implementation_figures as F

    drawn = {}
    real_save = F.save

    def spy(fig, stem):
        drawn[Path(stem).name] = [
            [(ln.get_xdata()[0], ln.get_color()) for ln in ax.get_lines()
             if ln.get_marker() == "x" and len(ln.get_xdata())] for ax in fig.axes]
        return real_save(fig, stem)

    monkeypatch.setattr(F, "save", spy)
    out = tmp_path / "tables"
    implementation_step(rows, out / "implementation.csv", out / "implementation.md",
                        out / "implementation_delay.csv", tmp_path / "figures",
                        tmp_path / "log.txt")
    for axis in AXES:
        for ext in ("png", "svg"):
            assert (tmp_path / "figures" / f"implementation_{axis}.{ext}").stat().st_size > 0
    from reports.figures import COLORS

    # d = 2 and d = 5 of NFTSMC1 did not complete: a cross in its colour in both panels
    assert drawn["implementation_delay_steps"] == [[(2, COLORS["NFTSMC1"]),
                                                    (5, COLORS["NFTSMC1"])]] * 2
    assert drawn["implementation_noise"] == [[], []]
    md = (out / "implementation.md").read_text()
    assert "| NFTSMC1, paper | d = 5 | diverged |" in md


def test_the_delay_table_is_d1_against_d0_on_every_metric(tmp_path):
    def value(law, pset, axis, i):
        return 1e-6 * (1 + i), 100.0 * (1 + 3 * i), "completed"

    d = delay_frame(write_study(tmp_path, value))
    r = d[(d["law"] == "NFTSMC2") & (d["metric"] == "chattering[1]")].iloc[0]
    assert (r["d0"], r["d1"]) == (50.0, 200.0) and r["rel_diff"] == pytest.approx(3.0)
    assert set(zip(d["law"], d["params"], strict=True)) == set(CASES)
    fx = d[(d["law"] == "FxNTSMC") & (d["params"] == "paper")]
    assert {"rmse_e2", "settle_s[3]", "peak_tau[1]", "observer_rmse[2]"} <= set(fx["metric"])


def _reference(root: Path, cases=CASES, jacobi=lambda law, d1: d1, d0=(1e-4, 1000.0),
               d1=(2e-4, 700.0)) -> dict:
    """The same-plant runs of the Jacobi comparison, as reference_delay_cases gives them:
    d = 0, d = 1 and the Jacobi run on the reference plant; jacobi(law, d1 metrics) ->
    the Jacobi run's metrics; d0, d1: (rmse, chattering) of those runs (`_metrics`)."""
    out = {}
    for law, pset in cases:
        files = {}
        for name, m in (("d0", _metrics(law, pset, *d0)), ("d1", _metrics(law, pset, *d1))):
            files[name] = m
        files["jacobi"] = jacobi(law, json.loads(json.dumps(files["d1"])))
        case = root / "system" / law / pset
        case.mkdir(parents=True, exist_ok=True)
        out[f"{law}/{pset}"] = {"law": law, "set": pset}
        for name, m in files.items():
            (case / f"{name}.json").write_text(json.dumps(m))
            out[f"{law}/{pset}"][name] = str(case / f"{name}.json")
    return out


def test_the_delay_table_compares_runs_on_one_plant(tmp_path):
    """The Jacobi run (reference plant) is compared with the d = 1 and d = 0 runs of its
    own plant, never with the study's PyBullet runs (issue 23's review)."""
    def jacobi(law, m):
        m["chattering"] = [c * 1.01 for c in m["chattering"]]  # 1 % from d = 1
        return m

    rows = write_study(tmp_path, lambda law, pset, axis, i: (
        1e-6 * (1 + i), 100.0 * (1 + 3 * i), "completed"))
    ref = _reference(tmp_path, jacobi=jacobi)
    d = delay_frame(rows, json.dumps(ref))
    assert set(d["plant"]) == {"pybullet", "reference"}
    for _, g in d.groupby(["law", "params", "plant"]):
        assert len(g) == len(set(g["metric"]))  # one plant per comparison: no row twice
    py = d[d["plant"] == "pybullet"]
    assert py["jacobi"].isna().all() and py["jacobi_vs_d1"].isna().all()
    r = d[(d["law"] == "NFTSMC2") & (d["plant"] == "reference")
          & (d["metric"] == "chattering[1]")].iloc[0]
    m = {k: json.loads(Path(ref["NFTSMC2/paper"][k]).read_text())["chattering"][0]
         for k in ("d0", "d1", "jacobi")}
    assert (r["d0"], r["d1"], r["jacobi"]) == (m["d0"], m["d1"], m["jacobi"])
    assert r["jacobi_vs_d1"] == pytest.approx(abs(m["jacobi"] - m["d1"]) / m["d1"])
    assert r["jacobi_vs_d1"] == pytest.approx(0.01)
    assert r["jacobi_vs_d0"] == pytest.approx(abs(m["jacobi"] - m["d0"]) / m["d0"])
    # the study's PyBullet d = 1 run is another number: mixing the plants would show it
    pyd1 = py[(py["law"] == "NFTSMC2") & (py["metric"] == "chattering[1]")].iloc[0]["d1"]
    assert abs(m["jacobi"] - pyd1) / pyd1 > 0.5


def test_the_report_states_the_expected_agreement_and_the_measured_one(tmp_path):
    from reports.implementation_report import delay_explanation

    def jacobi(law, m):
        if law == "FxNTSMC":  # the observer read after the step: its RMSE 5x, the rest d = 1
            m["observer_rmse"] = [0.2] * 3
        return m

    rows = write_study(tmp_path, lambda law, pset, axis, i: (1e-6, 100.0, "completed"))
    d = delay_frame(rows, _reference(tmp_path, jacobi=jacobi))
    table, summaries = delay_explanation(d)
    assert len(table) == 2 * len(CASES)
    ref = [r for r in table if r["plant"] == "reference (RK4)"]
    py = [r for r in table if r["plant"] == "PyBullet"]
    assert len(ref) == len(py) == len(CASES) and all(r["jacobi_d1"] == "—" for r in py)
    nft = next(r for r in ref if r["case"] == "NFTSMC1, paper")
    assert nft["jacobi_d1"] == "0 %" and nft["jacobi_d0"] != "—"
    nft = next(s for s in summaries if s.startswith("NFTSMC1, paper"))
    assert "within 0 % of d = 1" in nft
    assert "as predicted for a law without state, identical to d = 1 but for the first " \
        "step's torque (within 5 %)" in nft
    fx = next(s for s in summaries if s.startswith("FxNTSMC, paper"))
    assert "for a law with state no agreement is predicted" in fx and "predicted for a law " \
        "without" not in fx
    assert "observer's RMSE (observer_rmse[1]): Jacobi 0.200, d = 0 0.0400, d = 1 0.0400" in fx
    assert "the other metrics are within 0 % of d = 1" in fx


def _summary(tmp_path, law, jacobi, d0=(1e-4, 1000.0), d1=(2e-4, 700.0)) -> str:
    """The Jacobi summary of one case (law, paper) from the runs `_reference` writes."""
    from reports.implementation_report import delay_explanation

    rows = write_study(tmp_path, lambda law, pset, axis, i: (1e-6, 100.0, "completed"))
    ref = _reference(tmp_path, cases=[(law, "paper")], jacobi=jacobi, d0=d0, d1=d1)
    _, summaries = delay_explanation(delay_frame(rows, ref))
    assert len(summaries) == 1
    return summaries[0]


def _chattering(total):
    def jacobi(law, m):
        m["chattering"] = [total * f for f in (0.5, 0.3, 0.2)]  # _metrics' joint shares
        return m
    return jacobi


@pytest.mark.parametrize("jacobi, within", [((367.5, 220.5, 147.0), True),  # 5 % exactly
                                            ((367.6, 220.5, 147.0), False)])
def test_a_stateless_law_is_predicted_within_5_percent_of_d1(tmp_path, jacobi, within):
    """NFTSMC1 (no state): the Jacobi run is predicted to be d = 1 but for the first step's
    torque; d = 1's chattering per joint is 350, 210, 140 (`_metrics` of 700)."""
    def fn(law, m):
        m["chattering"] = list(jacobi)
        return m

    s = _summary(tmp_path, "NFTSMC1", fn)
    assert ("as predicted for a law without state" in s) is within, s
    assert ("not the agreement within 5 % predicted for a law without state" in s) \
        is not within, s
    assert "law with state" not in s and "tell the delay apart" not in s


def test_a_law_with_state_near_d0_is_no_agreement_predicted(tmp_path):
    """FxNTSMC-like (the 20 s paper case): the RMSEs alike, the Jacobi run's chattering 20 %
    off d = 1 and within 5 % of d = 0; the summary predicts no agreement, says it is nearer
    d = 0, and the delay (20 %) is more than twice the nearer distance (4 %): told apart."""
    s = _summary(tmp_path, "FxNTSMC", _chattering(960.0), d0=(1e-4, 1000.0),
                 d1=(1e-4, 800.0))
    assert "the Jacobi run is within 20.0 % of d = 1 (worst chattering[1]) and 4.00 % of " \
        "d = 0" in s
    assert "for a law with state no agreement is predicted" in s
    assert "nearer d = 0" in s and "agree" not in s.replace("no agreement", "")
    assert "d = 1 moves the metrics other than the observer's RMSE by up to 20.0 % " \
        "(chattering[1])" in s
    assert "the delay told apart" in s and "do not tell" not in s


def test_the_delay_rule_twice_the_nearer_distance(tmp_path):
    """The Jacobi run 10 % from d = 0 and 13 % from d = 1, which are 3 % apart: the schedule's
    differences exceed the delay's, these runs do not tell the delay apart."""
    s = _summary(tmp_path, "FxNTSMC", _chattering(1100.0), d0=(1e-4, 1000.0),
                 d1=(1e-4, 970.0))
    assert "other than the observer's RMSE by up to 3.00 %" in s
    assert s.endswith("these runs do not tell the delay apart."), s


def test_the_report_section(tmp_path):
    from reports.implementation_report import implementation_section

    rows = write_study(tmp_path / "results", lambda law, pset, axis, i: (
        1e-6, 50.0 if law == "FxNTSMC" else 1000.0,
        "diverged" if (law, axis, i) == ("NFTSMC2", "noise", 3) else "completed"))
    tables = tmp_path / "results" / "tables"
    implementation_step(rows, tables / "implementation.csv", tables / "implementation.md",
                        tables / "implementation_delay.csv", tmp_path / "results" / "figures",
                        tmp_path / "log.txt",
                        reference=_reference(tmp_path, cases=[("NFTSMC1", "paper")]))
    config = {"results": str(tmp_path / "results"),
              "studies": {"implementation": {"laws": ["FxNTSMC"]}, "fmi_system": {}}}
    s = implementation_section(config, tables / "table4.csv", tmp_path / "results" / "figures")
    assert s["present"] and len(s["figures"]) == 4 and len(s["verdicts"]) == 16
    assert [b["axis"] for b in s["tables"]] == list(AXES)
    bad = [r for b in s["tables"] for r in b["rows"] if r["cls"] == "bad"]
    assert len(bad) == 1 and bad[0]["status"].startswith("diverged: |dq|")
    jac = next(r for r in s["delay"] if r["case"] == "NFTSMC1, paper"
               and r["plant"] == "reference (RK4)")
    assert jac["jacobi_d1"] == "0 %" and s["system_present"]
    assert len(s["delay_summaries"]) == 1
    # the rules of the summaries beside them: the tolerance with the values it is chosen
    # from, no prediction for a law with state, the delay rule
    rules = s["jacobi_rules"]
    assert "tolerance 5 %" in rules["stateless"] and "NFTSMC1 1.4 %" in rules["stateless"]
    assert "no agreement predicted" in rules["stateful"]
    assert "2 min(Jacobi vs d = 1, Jacobi vs d = 0)" in rules["delay"]
    assert "do not tell the delay apart" in rules["delay"]
    assert implementation_section({"studies": {}}, tables / "table4.csv", tmp_path)[
        "configured"] is False


def study_report(tmp_path: Path):
    """A sweep and the study's tables and figures written under `tmp_path`: (the sweep's
    files, the study's rows, the tables folder, render(config) -> the report's HTML built
    from them with that config)."""
    from reports.report import build_report
    from tests.test_report import write_sweep

    sweep = write_sweep(tmp_path)
    rows = write_study(tmp_path / "study")
    tables = sweep["csv"].parent
    implementation_step(rows, tables / "implementation.csv", tables / "implementation.md",
                        tables / "implementation_delay.csv", sweep["figures"],
                        tmp_path / "log.txt")

    def render(config):
        out = tmp_path / "report.html"
        build_report(table_csv=sweep["csv"], figures_dir=sweep["figures"],
                     provenance={"git_commit": "abc", "versions": {}, "host": "h"},
                     delta_rms={}, config=config, out_html=out)
        return out.read_text()

    return sweep, rows, tables, render


def test_the_report_shows_the_section_or_says_it_was_not_run(tmp_path):
    render = study_report(tmp_path)[3]
    html = render({"results": str(tmp_path / "results"),
                   "studies": {"implementation": {"laws": ["FxNTSMC"]}}})
    assert 'href="#implementation"' in html and '<h2 id="implementation">' in html
    for axis in ("step-s", "delay-steps", "noise", "encoder-counts"):
        assert f'<figure id="impl-{axis}">' in html
    assert html.count("Robustness rule:") == 1 and "impl-absent" not in html
    assert "No Jacobi run to compare with this configuration" in html  # no fmi_system study
    assert 'class="impl-absent"' in render({"studies": {"paper_case": {}}})


def test_the_intro_says_the_configs_own_axis_values(tmp_path):
    """The section's introduction from the study's config: the default config's values,
    and another config's, each read back from the rendered report."""
    from html import unescape

    import yaml

    sweep, rows, tables, report = study_report(tmp_path)

    def render(config):
        text = report(config)
        text = text[text.index('<h2 id="implementation">'):text.index('id="impl-verdicts"')]
        return " ".join(unescape(text).split())  # the template's line breaks as spaces

    default = yaml.safe_load((Path(__file__).resolve().parents[1] / "workflows/config.yaml")
                             .read_text())
    html = render(default)
    for text in ("h ∈ {0.5, 1, 2, 5} ms with the plant's substep held at 0.1 ms",
                 "d ∈ {0, 1, 2, 5}", "(σ_q, σ_dq) ∈ {0, (1e-5, 1e-3), (1e-4, 1e-2), (1e-3, "
                 "1e-1)} rad, rad/s (seed 0)", "N ∈ {none, 2^20, 2^16, 2^12}",
                 "FxNTSMC (paper, equal-gain), NFTSMC1 (paper) and NFTSMC2 (paper)",
                 "s = 0.2, the paper's p(0)", "20 s", "h = 1 ms without any effect"):
        assert text in html, text
    other = {"defaults": {"duration_s": 5.0, "step_s": 0.002}, "studies": {"implementation": {
        "laws": ["NFTSMC2"], "params": ["paper"], "ics": ["on-path"], "scales": [0.3],
        "substep_s": 2e-4, "noise_seed": 7,
        "axes": {"step_s": [0.001, 0.004], "delay_steps": [0, 3],
                 "noise": [[0.0, 0.0], [2.5e-5, 3e-3]], "encoder_counts": [None, 1000]}}}}
    html = render(other)
    for text in ("h ∈ {1, 4} ms with the plant's substep held at 0.2 ms", "d ∈ {0, 3}",
                 "(σ_q, σ_dq) ∈ {0, (2.5e-5, 3e-3)} rad, rad/s (seed 7)", "N ∈ {none, 1000}",
                 "for NFTSMC2 (paper):", "s = 0.3, initial condition on-path, 5 s",
                 "h = 2 ms without any effect"):
        assert text in html, text
    for text in ("{0.5, 1, 2, 5}", "{0, 1, 2, 5}", "2^20", "equal-gain", "20 s"):
        assert text not in html, text
    # an axis the config leaves out is not described
    del other["studies"]["implementation"]["axes"]["encoder_counts"]
    assert "encoder of N" not in render(other)
    # the figures' captions and implementation.md read from the same config
    from reports.implementation_report import implementation_section

    s = implementation_section(other, tables / "table4.csv", sweep["figures"])
    step = next(f for f in s["figures"] if f["id"] == "impl-step-s")["caption"]
    noise = next(f for f in s["figures"] if f["id"] == "impl-noise")["caption"]
    assert step.startswith("The controller period h ∈ {1, 4} ms with the plant's substep "
                           "held at 0.2 ms") and "(seed 7)" in noise
    implementation_step(rows, tables / "implementation.csv", tables / "implementation.md",
                        tables / "implementation_delay.csv", sweep["figures"],
                        tmp_path / "log.txt", config=other)
    md = (tables / "implementation.md").read_text()
    assert "d ∈ {0, 3}" in md and "s = 0.3, initial condition on-path, 5 s, h = 2 ms" in md
    assert "{0, 1, 2, 5}" not in md


def test_the_report_prints_the_jacobi_rules_beside_the_summaries(tmp_path):
    from html import unescape

    from reports.report import build_report
    from tests.test_report import write_sweep

    sweep = write_sweep(tmp_path)
    tables = sweep["csv"].parent
    implementation_step(write_study(tmp_path / "study"), tables / "implementation.csv",
                        tables / "implementation.md", tables / "implementation_delay.csv",
                        sweep["figures"], tmp_path / "log.txt", reference=_reference(tmp_path))
    out = tmp_path / "report.html"
    build_report(table_csv=sweep["csv"], figures_dir=sweep["figures"],
                 provenance={"git_commit": "abc", "versions": {}, "host": "h"}, delta_rms={},
                 config={"studies": {"implementation": {"laws": ["FxNTSMC"]},
                                     "fmi_system": {}}}, out_html=out)
    html = unescape(out.read_text())
    html = html[html.index('id="impl-jacobi"'):html.index('id="impl-table"')]
    assert html.count('class="impl-jacobi-summary"') == len(CASES)
    last = html.rindex('class="impl-jacobi-summary"')
    for rule in ("Jacobi rule, law without state:", "Jacobi rule, law with state:",
                 "Delay rule:", "do not tell the delay apart"):
        assert html.index(rule) > last, rule
    # the text above the table says what the summaries say, per kind of law
    assert "For a law with state (FxNTSMC's observer) no agreement with d = 1 is predicted" \
        in " ".join(html.split())


def test_the_figures_labels_and_captions_say_the_configs_own_values(tmp_path, monkeypatch):
    """The x labels, the captions and the intro's centre from the study's config and data:
    the default config's substep, step and noise ratio, and another config's (a study that
    sets its own h and a delay for every run: its centre is not 'without any effect')."""
    import yaml

    import reports.implementation_figures as F
    from reports.implementation_report import implementation_section

    labels = {}
    real_save = F.save

    def spy(fig, stem):
        labels[Path(stem).name.removeprefix("implementation_")] = fig.axes[0].get_xlabel()
        return real_save(fig, stem)

    monkeypatch.setattr(F, "save", spy)

    def run(config, ratio=None):
        rows = write_study(tmp_path / "study")
        for r in rows:
            if ratio and r["axis"] == "noise" and r["value"][0]:
                r["value"] = [r["value"][0], ratio * r["value"][0]]
        out = tmp_path / "tables"
        implementation_step(rows, out / "implementation.csv", out / "implementation.md",
                            out / "implementation_delay.csv", tmp_path / "figures",
                            tmp_path / "log.txt", config=config)
        s = implementation_section(config, out / "table4.csv", tmp_path / "figures")
        return dict(labels), {f["id"]: f["caption"] for f in s["figures"]}, s["intro"]

    default = yaml.safe_load((Path(__file__).resolve().parents[1] / "workflows/config.yaml")
                             .read_text())
    got, captions, intro = run(default)
    assert got["step_s"] == "controller period h (ms), plant substep 0.1 ms"
    assert got["delay_steps"] == "delay d (controller steps of 1 ms)"
    assert got["noise"] == "σ_q (rad); σ_dq = 100 σ_q (rad/s)"
    assert captions["impl-delay-steps"].endswith(
        "Every other field is the centre's (s = 0.2, the paper's p(0) = (−1.6, −1, −0.5) rad, "
        "20 s, h = 1 ms without any effect).")
    other = {"defaults": {"duration_s": 5.0, "step_s": 0.001, "substeps": 4},
             "studies": {"implementation": {
                 "laws": ["NFTSMC2"], "params": ["paper"], "ics": ["paper"], "scales": [0.3],
                 "step_s": 0.004, "delay_steps": 1, "noise_seed": 7,
                 "axes": {"step_s": [0.004, 0.008], "noise": [[0.0, 0.0], [1e-5, 1.2e-3]],
                          "encoder_counts": [None, 1000]}}}}
    got, captions, intro = run(other, ratio=120.0)
    assert got["step_s"] == "controller period h (ms), 4 plant substeps per step"
    assert got["delay_steps"] == "delay d (controller steps of 4 ms)"
    assert got["noise"] == "σ_q (rad); σ_dq = 120 σ_q (rad/s)"
    assert (intro["step"], intro["centre_effects"]) == ("h = 4 ms", "with d = 1")
    for caption in captions.values():
        assert caption.endswith("Every other field is the centre's (s = 0.3, the paper's p(0) "
                                "= (−1.6, −1, −0.5) rad, 5 s, h = 4 ms with d = 1).")
        assert "paper case" not in caption and "0.1 ms" not in caption
    # noise values of more than one ratio: the label says where they are
    from reports.implementation import axis_labels, implementation_frame

    rows = write_study(tmp_path / "study")
    for k, r in enumerate(r for r in rows if r["axis"] == "noise" and r["value"][0]):
        r["value"] = [r["value"][0], (10.0 + k) * r["value"][0]]
    assert axis_labels(other, implementation_frame(rows))["noise"] == (
        "σ_q (rad); σ_dq (rad/s) per run in the table")


def test_the_reports_study_keys_are_the_sweeps():
    from cosim.sweep import STUDY_SCENARIO_KEYS
    from reports.implementation import STUDY_KEYS

    assert STUDY_KEYS == STUDY_SCENARIO_KEYS


def test_architecture_names_the_delay_tables_columns_and_rows():
    """implementation_delay.csv's contract: ARCHITECTURE.md names its columns in order and
    its rows (one per law, set, plant and metric; the Jacobi columns on the reference rows)."""
    from reports.implementation_steps import DELAY_COLUMNS

    doc = " ".join((Path(__file__).resolve().parents[1] / "ARCHITECTURE.md").read_text()
                   .split())
    at = doc.index("`results/tables/implementation_delay.csv`")
    text = doc[at:doc.index("## Invariants", at)]
    assert "columns " + ", ".join(f"`{c}`" for c in DELAY_COLUMNS) in text
    assert "one row per law, set, plant and metric" in text
    assert "the reference rows carry the Jacobi columns" in text
