"""The Monte Carlo verdict (each outcome of its rule on synthetic samples) and the report's
"Monte Carlo" section: with the study, without it, and configured but not yet run."""

from __future__ import annotations

import re

import pytest
from markupsafe import escape

from reports import monte_carlo as MC
from reports.claims import FAILS, HOLDS, PARTLY, ROBUSTNESS_RULE, UNKNOWN, claim_robustness
from reports.monte_carlo_figures import all_figures, most_influential, spearman
from reports.report import build_report
from reports.tables import fmt_number
from tests import mc_samples as S
from tests.test_report import write_sweep


def _summary(tmp_path, n, laws=S.LAWS, special=None):
    return MC.summary_frame(MC.samples_frame(S.write_study(tmp_path, n=n, laws=laws,
                                                           special=special)))


def _fx(i_list, **kw):
    return {("FxNTSMC", i): kw for i in i_list}


@pytest.mark.parametrize("n, laws, special, verdict, says", [
    (20, S.LAWS, None, HOLDS, "20 of 20 sampled robots succeed"),
    # exactly 95 %: still holds (at least 95 %)
    (20, S.LAWS, _fx([4], never=(2,)), HOLDS, "19 of 20"),
    # every robot tracked, but no better than a baseline: the comparison fails
    (20, S.LAWS, _fx(range(20), level=1e-4), PARTLY, "not below every baseline's interval"),
    (20, ("FxNTSMC",), None, PARTLY, "no baseline in the study"),
    (10, S.LAWS, _fx([1], never=(3,)), PARTLY, "9 of 10"),
    (10, S.LAWS, _fx([1, 6], status="diverged"), PARTLY, "8 of 10"),  # exactly 80 %
    (10, S.LAWS, _fx([1, 2, 6], status="diverged"), FAILS, "7 of 10"),
    (9, S.LAWS, None, UNKNOWN, "9 FxNTSMC sample(s)"),
])
def test_each_outcome_of_the_robustness_rule(tmp_path, n, laws, special, verdict, says):
    v = claim_robustness(_summary(tmp_path, n, laws, special))
    assert v.verdict == verdict, v.evidence
    assert says in v.evidence and v.figure == "monte-carlo"


def test_no_study_is_not_tested():
    assert claim_robustness(None).verdict == UNKNOWN


def test_only_the_paper_set_counts(tmp_path):
    s = _summary(tmp_path, 20)
    s["params"] = "equal-gain"
    assert claim_robustness(s).verdict == UNKNOWN


def _ranks_by_hand(v):
    order = sorted(range(len(v)), key=lambda i: v[i])
    ranks = [0.0] * len(v)
    i = 0
    while i < len(order):
        j = i
        while j + 1 < len(order) and v[order[j + 1]] == v[order[i]]:
            j += 1
        for k in range(i, j + 1):
            ranks[order[k]] = (i + j) / 2 + 1
        i = j + 1
    return ranks


def _pearson(a, b):
    ma, mb = sum(a) / len(a), sum(b) / len(b)
    cov = sum((x - ma) * (y - mb) for x, y in zip(a, b, strict=True))
    return cov / (sum((x - ma) ** 2 for x in a) * sum((y - mb) ** 2 for y in b)) ** 0.5


def test_spearman_against_ranks_by_hand():
    x = [0.3, 0.1, 0.1, 0.7, 0.5, 0.2, 0.9]
    y = [2.0, 1.0, 5.0, float("inf"), 3.0, 1.0, 4.0]
    assert spearman(x, y) == pytest.approx(_pearson(_ranks_by_hand(x), _ranks_by_hand(y)))
    assert spearman([1, 1, 1, 1], [1, 2, 3, 4]) != spearman([1, 1, 1, 1], [1, 2, 3, 4])  # NaN


def test_the_most_influential_parameter_is_the_one_that_drives_the_rmse(tmp_path):
    df = MC.samples_frame(S.write_study(tmp_path, n=15, special={("NFTSMC1", 2): {
        "status": "diverged"}}))
    for law in S.LAWS:
        name, rho = most_influential(df[df["law"] == law])
        assert name == "payload_kg" and rho > 0.8, (law, name, rho)


def _study_files(root, n=12, special=None):
    """The Monte Carlo outputs beside a synthetic sweep, as the rules leave them."""
    paths = S.write_study(root, n=n, special=special)
    tables = root / "results/tables"
    MC.write_samples_table(paths, tables / "monte_carlo.csv")
    MC.write_summary(tables / "monte_carlo.csv", tables / "monte_carlo_summary.csv",
                     tables / "monte_carlo_summary.md")
    all_figures(MC.samples_frame(paths), "paper", root / "results/figures/monte_carlo")


def _render(tmp_path, config_extra, mc_study=None):
    """The report of a synthetic sweep; mc_study: keyword arguments of _study_files, whose
    outputs are then beside the sweep's."""
    sweep = write_sweep(tmp_path)
    if mc_study is not None:
        _study_files(tmp_path, **mc_study)
    out = tmp_path / "results/report/report.html"
    delta = {f"{p}/{i}": 2.0 for p in ("paper", "equal-gain") for i in (1, 2, 3)}
    build_report(table_csv=sweep["csv"], figures_dir=sweep["figures"],
                 provenance={"git_commit": "abc", "versions": {"numpy": "2"}, "host": "h"},
                 delta_rms=delta, config={"results": "results", "studies": {}, **config_extra},
                 out_html=out)
    return out.read_text(encoding="utf-8")


def _mc(html):
    return html[html.index('id="monte-carlo"'):html.index('id="failed"')]


def _verdicts(html):
    part = html[html.index('id="verdicts"'):html.index('id="table4"')]
    return re.findall(r'<span class="v-([a-z-]+)">', part)


MC_CONFIG = {"monte_carlo": {"samples": 12, "seed": 1}}


def test_the_report_shows_the_study_its_figures_and_its_verdict(tmp_path):
    html = _render(tmp_path, MC_CONFIG,
                   {"special": {("NFTSMC1", 3): {"status": "diverged"}}})
    sec = _mc(html)
    assert len(_verdicts(html)) == 6 and _verdicts(html)[-1] == "holds"
    assert 'class="l v-holds">holds<' in sec and str(escape(ROBUSTNESS_RULE)) in sec
    assert str(escape(MC.SUCCESS_RULE)) in sec
    for name in MC.FIGURE_NAMES:
        fid = f"mc-{name.replace('_', '-')}-paper"
        assert re.search(rf'<figure id="{fid}">\s*<img src="data:image/png;base64,', sec), fid
    # the success table: NFTSMC1's diverged run, with its rate and interval in one format
    row = re.search(r"<td class=\"l\">NFTSMC1</td><td class=\"l\">paper</td>((<td>[^<]*</td>)+)",
                    sec).group(1)
    cells = re.findall(r"<td>([^<]*)</td>", row)
    lo, hi = MC.wilson(11, 12)
    assert cells == ["12", "11", "11", fmt_number(11 / 12),
                     f"{fmt_number(lo)} – {fmt_number(hi)}"]
    assert "observer RMSE, worst joint (rad/s²)</td><td class=\"l\">FxNTSMC" in sec
    assert "observer RMSE, worst joint (rad/s²)</td><td class=\"l\">NFTSMC1" not in sec
    toc = html[html.index('<nav class="toc"'):html.index("</nav>")]
    assert 'href="#monte-carlo"' in toc
    # 3 significant digits, one format per column: each metric's medians, intervals and
    # ranges all scientific or none (counts of runs aside: integers)
    groups = {}
    for metric, cells in re.findall(r'<tr><td class="l">([^<]*)</td>(.*?)</tr>', sec, re.S):
        vals = [v for c in re.findall(r"<td>([^<]*)</td>", cells) for v in c.split(" – ")
                if re.fullmatch(r"-?[0-9][0-9.e+-]*", v) and not v.isdigit()]
        groups.setdefault(metric, []).extend(vals)
    numeric = [v for vals in groups.values() for v in vals]
    assert numeric and all(float(f"{float(c):.3g}") == float(c) for c in numeric)
    for metric, vals in groups.items():
        sci = ["e" in v for v in vals]
        assert all(sci) or not any(sci), (metric, vals)
    assert any(all("e" in v for v in vals) for vals in groups.values() if vals)


def test_without_the_study_the_section_says_so_and_a_stale_summary_is_ignored(tmp_path):
    html = _render(tmp_path, {}, {})  # the study's files, left by an earlier configuration
    sec = _mc(html)
    assert "Not run: this configuration has no" in sec and "<figure" not in sec
    assert len(_verdicts(html)) == 5


def test_configured_but_without_a_summary(tmp_path):
    html = _render(tmp_path, MC_CONFIG)
    sec = _mc(html)
    assert "is missing or empty" in sec and "not tested" in sec
    assert _verdicts(html)[-1] == "not-tested"
