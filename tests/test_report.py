"""The HTML report rendered from a small synthetic sweep with a diverged run, and the one
number format of every table."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import pytest

from reports.report import FIGURES, build_report
from reports.tables import fmt_number, table4_markdown, write_tables


@pytest.mark.parametrize("x, text", [
    (0.6241, "0.624"), (0.11e-2, "0.00110"), (0.3744e-3, "3.74e-4"), (0.1595e-7, "1.60e-8"),
    (1.869913, "1.87"), (12.345, "12.3"), (913.0, "913"), (1547.29, "1550"),
    (103807.5, "1.04e5"), (-2.5e-5, "-2.50e-5"), (0.0, "0"), (0.0099996, "0.0100"),
    (0.00099996, "0.00100"), (0.000998, "9.98e-4"), (None, "—"), (float("nan"), "—"),
    (float("inf"), "∞"), ("diverged", "diverged"),
])
def test_number_format(x, text):
    """3 significant digits; scientific below 1e-3 (and from 1e5 up)."""
    assert fmt_number(x) == text


def _metrics(law, pset, *, status="completed", rmse=1.23456e-4, n=3):
    done = status == "completed"
    m = {"law": law, "params": pset, "ic": "paper", "scale": 0.2, "status": status,
         "reason": "" if done else "|dq| = 1.2e3 rad/s exceeds max_velocity_rps",
         "rmse_ex": rmse if done else None, "rmse_ey": rmse if done else None,
         "rmse_ez": rmse if done else None, "window_s": [2.0, 20.0] if done else None,
         "initial_error": [1.31, 0.97, 0.66],
         "sliding_bound_s": 1.869913588723424 if law == "FxNTSMC" else None}
    for i in range(1, n + 1):
        m[f"rmse_e{i}"] = rmse if done else None
    for key, v in (("settle_s", 3.21), ("peak_tau", 812.3456), ("chattering", 1547.29),
                   ("observer_rmse", 0.0427 if law == "FxNTSMC" else None)):
        m[key] = [v] * n if done and v is not None else None
    return m


def write_sweep(root: Path, diverged=("NFTSMC2", "equal-gain")) -> dict[str, Path]:
    """The paper case's six runs as the workflow leaves them (metrics.json per run, the
    tables, one PNG per figure of the report); `diverged` names the run that blew up."""
    files = []
    runs = {}
    for law in ("FxNTSMC", "NFTSMC1", "NFTSMC2"):
        for pset in ("paper", "equal-gain"):
            status = "diverged" if (law, pset) == diverged else "completed"
            path = root / "results/runs" / law / pset / "paper/s0.2/metrics.json"
            path.parent.mkdir(parents=True)
            path.write_text(json.dumps(_metrics(law, pset, status=status)))
            files.append(path)
            runs[f"{law}/{pset}/paper/s0.2"] = ["paper_case"]
    csv, md = root / "results/tables/table4.csv", root / "results/tables/table4.md"
    write_tables(files, csv, md, runs)
    figdir = root / "results/figures"
    figdir.mkdir(parents=True)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    for stem, _, _ in FIGURES:
        fig, ax = plt.subplots(figsize=(2, 1))
        ax.set_title(stem)
        fig.savefig(figdir / f"{stem}.png")
        plt.close(fig)
    return {"csv": csv, "md": md, "figures": figdir}


def render(tmp_path, **kw) -> str:
    sweep = write_sweep(tmp_path, **kw)
    out = tmp_path / "results/report/report.html"
    delta = {f"{p}/{i}": 2.0 for p in ("paper", "equal-gain") for i in (1, 2, 3)}
    build_report(table_csv=sweep["csv"], figures_dir=sweep["figures"],
                 provenance={"git_commit": "abc", "versions": {"numpy": "2"}, "host": "h"},
                 delta_rms=delta, config={"results": "results", "studies": {}},
                 out_html=out)
    return out.read_text(encoding="utf-8")


def _section(html: str, start: str, end: str) -> str:
    return html[html.index(f'id="{start}"'):html.index(f'id="{end}"')]


def test_report_from_a_sweep_with_a_diverged_run(tmp_path):
    html = render(tmp_path)
    failed = _section(html, "failed", "deviations")
    assert "NFTSMC2/equal-gain/paper/s0.2" in failed and "exceeds max_velocity_rps" in failed
    assert "NFTSMC1/" not in failed
    table4 = _section(html, "table4", "figures")
    assert table4.count(">diverged<") == 6  # its six Table 4 cells
    # one verdict per claim; the equal-gain comparisons leave out the set with the
    # diverged run, and the fixed-time rule has no initial-condition study to judge
    verdicts = _section(html, "verdicts", "table4")
    assert re.findall(r'<span class="v-([a-z-]+)">', verdicts) == [
        "holds", "holds", "does-not-hold", "not-tested", "does-not-hold"]
    evidence = re.sub(r'<div class="small rule">.*?</div>', "", verdicts, flags=re.S)
    assert "at equal switching gain" not in evidence and "equal-gain: FxNTSMC" not in evidence


def test_every_figure_of_the_report_is_shown(tmp_path):
    html = render(tmp_path)
    for stem, _title, _ in FIGURES:
        fig_id = stem.replace("_", "-")
        assert f'<figure id="{fig_id}">' in html, stem
    assert 'id="fig6-equal-gain"' in html


def _rows(table_html: str) -> list[list[str]]:
    return [re.findall(r"<td[^>]*>([^<]*)</td>", row)
            for row in re.findall(r"<tr[^>]*>(.*?)</tr>", table_html, re.S)]


def _is_number(c: str) -> bool:
    return re.fullmatch(r"-?[0-9][0-9.e+-]*", c) is not None


def _assert_one_format_per_column(rows: list[list[str]], where: str) -> int:
    """Every column's numbers are 3 significant digits, either all in scientific notation
    or none; returns how many columns held numbers."""
    width = max((len(r) for r in rows), default=0)
    columns = 0
    for j in range(width):
        col = [r[j] for r in rows if len(r) == width and _is_number(r[j])]
        if not col:
            continue
        columns += 1
        sci = ["e" in c for c in col]
        assert all(sci) or not any(sci), (where, j, col)
        for c in col:  # 3 significant digits, whichever notation
            assert float(f"{float(c):.3g}") == float(c), (where, j, c)
    return columns


def test_one_number_format_per_column_in_every_table(tmp_path):
    """No column mixes "9.00e-4" with "0.00110": Table 4's joint columns (the paper's
    0.00110 beside its 3.74e-4) are scientific throughout, in the report and table4.md;
    the other tables keep one format per column too."""
    html = render(tmp_path)
    table4 = _section(html, "table4", "figures")
    rows = _rows(table4[:table4.index("</table>")])
    assert _assert_one_format_per_column([r[2::2] for r in rows if r], "table4") == 6
    nftsmc1 = next(r for r in rows if r[:2] == ["NFTSMC1", "paper (Table 4)"])
    assert nftsmc1[2::2] == ["6.24e-1", "9.00e-4", "1.00e-4", "1.10e-3", "3.00e-4", "7.00e-4"]
    assert fmt_number(0.11e-2) == "0.00110"  # alone it is fixed-point; in its column, not
    runs = _section(html, "all-runs", "provenance")
    assert _assert_one_format_per_column(_rows(runs), "all runs") >= 6
    md = (tmp_path / "results/tables/table4.md").read_text()
    for block in md.split("## ")[1:3]:  # the two parameter sets, each a table of its own
        md_rows = [[c.strip() for c in line.strip("|").split("|")][1:]
                   for line in block.splitlines() if line.startswith(("| NFTSMC", "| FxNTSMC"))]
        values = [r[1:] for r in md_rows if r[0] != "ours/paper" and len(r) == 7]
        ratios = [r[1:] for r in md_rows if r[0] == "ours/paper"]
        assert "9.00e-4" in values[0] and "1.10e-3" in values[0]
        assert _assert_one_format_per_column(values, "table4.md") == 6
        assert ratios and _assert_one_format_per_column(ratios, "table4.md ratios") == 6


@pytest.mark.parametrize("fmt_in, fmt_out", [
    ([9e-4, 0.0011, 0.5], ["9.00e-4", "1.10e-3", "5.00e-1"]),
    ([0.0011, 0.5, 12.345], ["0.00110", "0.500", "12.3"]),
    ([None, float("inf"), 2e-5, "diverged"], ["—", "∞", "2.00e-5", "diverged"]),
    ([0.0, 1e-4], ["0", "1.00e-4"]), ([2e5, 3.0], ["2.00e5", "3.00e0"]),
])
def test_column_format(fmt_in, fmt_out):
    from reports.tables import fmt_column

    assert fmt_column(fmt_in) == fmt_out


def test_table4_ratio_is_ours_over_the_papers(tmp_path):
    """table4.csv's paper_ratio_<col> is ours / the paper's for the paper-case runs (NaN for
    the diverged one), and the report's ours/paper cells show those numbers."""
    import pandas as pd

    from reports.paper_values import TABLE4, TABLE4_COLUMNS

    html = render(tmp_path)
    df = pd.read_csv(tmp_path / "results/tables/table4.csv")
    for _, r in df.iterrows():
        for j, col in enumerate(TABLE4_COLUMNS):
            got = r[f"paper_ratio_{col}"]
            if r["status"] != "completed":
                assert math.isnan(got)
            else:
                assert got == pytest.approx(r[col] / TABLE4[r["law"]][j], rel=1e-12)
    table4 = _section(html, "table4", "figures")
    rows = _rows(table4[:table4.index("</table>")])
    fx = next(r for r in rows if r[:2] == ["FxNTSMC", "ours, paper"])
    ratios = [float(c) for c in fx[3::2]]
    want = [1.23456e-4 / v for v in TABLE4["FxNTSMC"]]
    assert ratios == pytest.approx(want, rel=6e-3)  # 3 significant digits
    paper = next(r for r in rows if r[:2] == ["FxNTSMC", "paper (Table 4)"])
    assert paper[3::2] == [""] * 6
    assert "ours/paper" in table4


def test_each_verdict_shows_its_rule(tmp_path):
    """Beside every verdict, in the same cell, the rule it follows from (e.g. the FxDO's
    "holds if below 5 % with the paper's gains and with equal gain")."""
    from reports import claims as C

    html = render(tmp_path)
    verdicts = _section(html, "verdicts", "table4")
    cells = re.findall(r'<td class="l"><span class="v-[a-z-]+">[^<]*</span>\s*'
                       r'<div class="small rule">Rule: ([^<]*)\.</div></td>', verdicts)
    rules = [C.CONVERGENCE_RULE, C.OBSERVER_RULE, C.CHATTERING_RULE, C.FIXED_TIME_RULE,
             C.ACCURACY_RULE]
    from markupsafe import escape

    assert cells == [str(escape(r)) for r in rules]


def test_markdown_lists_the_diverged_run_with_its_reason(tmp_path):
    sweep = write_sweep(tmp_path, diverged=("FxNTSMC", "paper"))
    import pandas as pd

    md = table4_markdown(pd.read_csv(sweep["csv"]))
    # the reason's '|' escaped: one Markdown cell, not a split row
    assert "| FxNTSMC | ours (paper) | diverged: \\|dq\\|" in md


def test_contents_anchors_resolve_and_config_is_folded(tmp_path):
    html = render(tmp_path)
    toc = html[html.index('<nav class="toc"'):html.index("</nav>")]
    targets = re.findall(r'href="#([^"]+)"', toc)
    ids = set(re.findall(r'id="([^"]+)"', html))
    assert len(targets) >= 8 and not [t for t in targets if t not in ids]
    assert "fig6-equal-gain" in targets
    prov = html[html.index('id="provenance"'):]
    assert re.search(r"<details>\s*<summary[^>]*>[^<]*configuration[^<]*</summary>\s*<pre",
                     prov)


def test_all_runs_table_has_every_column_under_a_sticky_header(tmp_path):
    html = render(tmp_path)
    runs = _section(html, "all-runs", "provenance")
    head = runs[runs.index("<thead>"):runs.index("</thead>")]
    body_row = runs[runs.index("<tbody>"):].split("</tr>")[0]
    # x, y, z + 3 joints x 5 groups of metrics, each under its own sub-heading
    assert head.count("<th>") == 3 + 3 * 5 == body_row.count("<td>")
    assert "RMSE, joints (rad)" in head and "observer RMSE (rad/s²)" in head
    css = html[html.index("<style>"):html.index("</style>")]
    assert re.search(r"\.runs thead th \{[^}]*position: sticky", css)
    assert re.search(r"\.runs \{[^}]*overflow: auto", css)


def test_provenance_lists_each_fmu_or_says_there_are_none(tmp_path):
    assert "No FMUs beside the results" in render(tmp_path / "none")
    fmus = tmp_path / "one/results/fmus"
    (fmus / "fmi3").mkdir(parents=True)
    (fmus / "fmi3/Broken.fmu").write_bytes(b"not a zip")
    html = render(tmp_path / "one")
    section = html[html.index('id="provenance-fmus"'):]
    assert "No FMUs" not in section and "fmus/fmi3/Broken.fmu" in section
    from reports.report import fmu_provenance

    (row,) = fmu_provenance(fmus)
    assert row["file"] == "fmus/fmi3/Broken.fmu" and row["fmi_version"] == "?"
    assert row["token"].startswith("unreadable") and row["validation"] == "not validated"
    assert not row["ok"] and row["size"] == "9 bytes"
