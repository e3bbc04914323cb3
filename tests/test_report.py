"""The HTML report rendered from a small synthetic sweep with a diverged run, and the one
number format of every table."""

from __future__ import annotations

import json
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
    assert re.findall(r'<td class="l v-([a-z-]+)">', verdicts) == [
        "holds", "holds", "does-not-hold", "not-tested", "does-not-hold"]
    assert "at equal switching gain" not in verdicts and "equal-gain: FxNTSMC" not in verdicts


def test_every_figure_of_the_report_is_shown(tmp_path):
    html = render(tmp_path)
    for stem, _title, _ in FIGURES:
        fig_id = stem.replace("_", "-")
        assert f'<figure id="{fig_id}">' in html, stem
    assert 'id="fig6-equal-gain"' in html


def test_one_number_format_in_every_table(tmp_path):
    """Every number in the report's and table4.md's tables is 3 significant digits
    (scientific below 1e-3), the paper's rows included."""
    html = render(tmp_path)
    cells = re.findall(r"<td>([^<]*)</td>", html)
    numeric = [c for c in cells if re.fullmatch(r"-?[0-9][0-9.e+-]*", c)]
    assert numeric and all(c == fmt_number(float(c)) for c in numeric), numeric
    assert "1.23e-4" in cells and "0.624" in cells and "1.60e-8" in cells  # ours, paper
    assert "812" in cells and "1550" in cells
    md = (tmp_path / "results/tables/table4.md").read_text()
    md_cells = [c.strip() for line in md.splitlines() if line.startswith("|")
                for c in line.strip("|").split("|")]
    md_numeric = [c for c in md_cells if re.fullmatch(r"-?[0-9][0-9.e+-]*", c)]
    assert md_numeric and all(c == fmt_number(float(c)) for c in md_numeric), md_numeric


def test_markdown_lists_the_diverged_run_with_its_reason(tmp_path):
    sweep = write_sweep(tmp_path, diverged=("FxNTSMC", "paper"))
    import pandas as pd

    md = table4_markdown(pd.read_csv(sweep["csv"]))
    assert "| FxNTSMC | ours (paper) | diverged: |dq|" in md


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
