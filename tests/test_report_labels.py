"""The report's labels describe what ran (NEWUSER_FINDINGS item 3): Table 4's heading and
the paper-case line come from the paper case's recorded scenario and the window its metrics
used; a window that is not Table 4's [2, 20] s says the ratios compare different windows;
studies that were not run say 'Not run'. The default config's words are unchanged."""

from __future__ import annotations

import json
import re
import shutil
from html import unescape
from pathlib import Path

import pytest

from cosim.scenario import Scenario
from reports.metrics import metrics_from_mcap
from reports.pipeline import FXNTSMC_NOT_RUN
from reports.tables import in_study, write_tables
from tests.report_figures import shown_figure_text
from tests.run_cache import cached_recording

ROOT = Path(__file__).resolve().parents[1]
HOST = {"hostname": "test", "wall_clock_utc": "fixed"}
DEFAULT_HTML = ("Paper case: s = 0.2, p(0) = (−1.6, −1, −0.5) rad, ṗ(0) = 0, 20 s, h = 1 ms, "
                "PyBullet plant with 10 substeps.")
DEFAULT_MD = ("Paper case (the `paper_case` study): s = 0.2, p(0) = (-1.6, -1, -0.5) rad, "
              "20 s, h = 1 ms.")


def _text(html: str) -> str:
    return re.sub(r"\s+", " ", unescape(re.sub(r"<[^>]+>", " ", html)))


def _sweep(tmp_path: Path, recordings: dict[str, Path]) -> Path:
    """results/ of the paper case from real recordings ('<law>/<set>' -> mcap): each run's
    metrics.json beside its run.mcap, then the tables as the workflow writes them."""
    files, runs = [], {}
    for key, mcap in recordings.items():
        law, pset = key.split("/")
        d = tmp_path / "results/runs" / law / pset / "paper/s0.2"
        d.mkdir(parents=True)
        shutil.copy(mcap, d / "run.mcap")
        m = metrics_from_mcap(d / "run.mcap")
        (d / "metrics.json").write_text(json.dumps(m))
        files.append(d / "metrics.json")
        runs[f"{law}/{pset}/paper/s0.2"] = ["paper_case"]
    csv = tmp_path / "results/tables/table4.csv"
    write_tables(files, csv, tmp_path / "results/tables/table4.md", runs)
    return csv


@pytest.fixture(scope="module")
def short_run(run_cache):
    """NFTSMC2, paper set, 2.1 s (Table 4's window holds its last 0.1 s)."""
    sc = Scenario(law="NFTSMC2", params="paper", duration_s=2.1, via="python")
    return cached_recording(run_cache, sc, HOST)


def test_a_short_paper_case_is_labelled_with_its_own_window(tmp_path, short_run):
    import pandas as pd

    from reports.case_labels import case_labels

    csv = _sweep(tmp_path, {"NFTSMC2/paper": short_run})
    said = case_labels(in_study(pd.read_csv(csv), "paper_case"))
    assert said.window == (2.0, 2.1) and not said.table4_window
    assert "2.1 s" in said.html_line and "20 s" not in said.html_line
    assert said.warning and "[2, 2.1] s, not Table 4's [2, 20] s" in said.warning
    md = (tmp_path / "results/tables/table4.md").read_text()
    assert md.startswith("# Table 4: RMSE over [2, 2.1] s")
    assert said.md_line in md and said.warning in md and "20 s" not in said.md_line


def test_the_report_heading_of_a_short_paper_case(tmp_path, short_run):
    from reports.report import build_report

    csv = _sweep(tmp_path, {"NFTSMC2/paper": short_run})
    out = tmp_path / "report.html"
    build_report(table_csv=csv, figures_dir=tmp_path / "results/figures",
                 provenance={"git_commit": "abc", "versions": {}, "host": "h"},
                 delta_rms={}, config={"results": "results", "studies": {}}, out_html=out)
    html = out.read_text(encoding="utf-8")
    section = _text(html[html.index('<h2 id="table4">'):html.index('<div class="scroll">')])
    assert "(t ∈ [2, 2.1] s)" in section and "(t ∈ [2, 20] s)" not in section
    assert "not Table 4's [2, 20] s: the ratios ours/paper compare different windows" in section
    assert "Paper case: s = 0.2, p(0) = (−1.6, −1, −0.5) rad, ṗ(0) = 0, 2.1 s, h = 1 ms, " \
           "PyBullet plant with 10 substeps." in section
    captions = _text(html[html.index('<h2 id="figures">'):html.index('<h2 id="animation">')])
    assert "RMS over [2, 20] s" not in captions


def test_the_default_words_where_the_default_ran(tmp_path, run_cache):
    """The default paper case (20 s, h = 1 ms, PyBullet with 10 substeps, via the FMU): the
    words the report and table4.md printed before they were read from the recordings."""
    import pandas as pd

    from reports.case_labels import case_labels

    sc = Scenario(law="FxNTSMC", params="paper", plant="pybullet")  # tests/test_closed_loop.py's
    csv = _sweep(tmp_path, {"FxNTSMC/paper": cached_recording(run_cache, sc, HOST)})
    # read from another directory: the recordings found under the csv's results folder
    df = pd.read_csv(csv)
    df["path"] = [p.replace(str(tmp_path), "elsewhere") for p in df["path"]]
    said = case_labels(in_study(df, "paper_case"), csv.parent.parent)
    assert said.html_line == DEFAULT_HTML and said.md_line == DEFAULT_MD
    assert said.window_text == "[2, 20] s" and said.warning is None and said.table4_window
    md = (tmp_path / "results/tables/table4.md").read_text()
    assert md.startswith("# Table 4: RMSE over [2, 20] s (m for e_x")
    assert DEFAULT_MD in md and "not Table 4's" not in md


def test_studies_that_did_not_run_say_not_run(tmp_path, short_run):
    """A config with the paper case only: the uncertainty, initial-condition and β figures
    say 'Not run' (as Monte Carlo and the implementation study do), with no image."""
    from reports.report import build_report

    csv = _sweep(tmp_path, {"NFTSMC2/paper": short_run})
    out = tmp_path / "report.html"
    build_report(table_csv=csv, figures_dir=tmp_path / "results/figures",
                 provenance={"git_commit": "abc", "versions": {}, "host": "h"},
                 delta_rms={}, config={"results": "results", "studies": {}}, out_html=out)
    html = out.read_text(encoding="utf-8")
    for fig, study in (("rmse-vs-scale", "uncertainty"), ("settle-vs-ic", "initial_condition"),
                       ("beta-sensitivity", "beta")):
        i = html.index(f'<figure id="{fig}">')
        block = html[i:html.index("</figure>", i)]
        assert "<img" not in block
        assert "Not run: this" in block and f"no <code>{study}</code> study" in block, block
    assert "Not run" in _text(html[html.index('<h2 id="monte-carlo">'):])


@pytest.mark.slow
def test_a_small_config_through_the_workflow_is_labelled_as_it_ran(tmp_path):
    """One law, 2.1 s, the paper case only, through the checkout's Snakefile: the report
    and table4.md say 2.1 s and the window [2, 2.1] s, warn that the ratios compare other
    windows, and the studies that did not run say so."""
    import subprocess
    import sys

    cfg = tmp_path / "small.yaml"
    cfg.write_text(
        f"results: {tmp_path / 'res'}\n"
        "defaults: {duration_s: 2.1, step_s: 0.001, substeps: 10, plant: pybullet, "
        "via: fmu, disturbance_scale: 1.0}\n"
        "gains: {FxNTSMC: {}, NFTSMC1: {}, NFTSMC2: {}, CTC: {}}\n"
        "initial_conditions: {}\n"
        "studies:\n"
        "  paper_case: {laws: [NFTSMC2], params: [paper], ics: [paper], scales: [0.2]}\n")
    r = subprocess.run([sys.executable, "-m", "snakemake", "--cores", "1", "--configfile",
                        str(cfg), "-s", str(ROOT / "Snakefile"), "-d", str(tmp_path / "wd"),
                        "--quiet"], capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    html = _text((tmp_path / "res/report/report.html").read_text(encoding="utf-8"))
    assert "Table 4: the paper's RMSE and ours (t ∈ [2, 2.1] s)" in html
    assert ("Paper case: s = 0.2, p(0) = (−1.6, −1, −0.5) rad, ṗ(0) = 0, 2.1 s, h = 1 ms, "
            "PyBullet plant with 10 substeps.") in html
    assert "the ratios ours/paper compare different windows" in html
    assert "no uncertainty study" in html and "no beta study" in html
    # Figures 3-4 (FxNTSMC's observer) say FxNTSMC was not run, and only that
    page = (tmp_path / "res/report/report.html").read_text(encoding="utf-8")
    for stem in ("fig3", "fig4"):
        assert shown_figure_text(page, tmp_path / "res/figures", stem) == FXNTSMC_NOT_RUN
    md = (tmp_path / "res/tables/table4.md").read_text()
    assert md.startswith("# Table 4: RMSE over [2, 2.1] s")
    assert "2.1 s, h = 1 ms" in md and "compare different windows" in md


def _case_frame(ratio_scale: dict[str, float]):
    """Paper-case rows of table4.csv whose RMSEs are the paper's times `ratio_scale[set]`,
    and a CTC run (not in the paper)."""
    import pandas as pd

    from reports.paper_values import TABLE4, TABLE4_COLUMNS

    rows = []
    for pset, k in ratio_scale.items():
        for law in (*TABLE4, "CTC"):
            vals = TABLE4.get(law, TABLE4["NFTSMC2"])
            rows.append({"law": law, "params": pset, "param_set": pset, "ic": "paper",
                         "scale": 0.2, "status": "completed", "reason": "",
                         "studies": "paper_case",
                         **{c: k * v for c, v in zip(TABLE4_COLUMNS, vals, strict=True)}})
    return pd.DataFrame(rows)


def test_table4_md_ratios_in_one_format_per_column_over_both_sets():
    """The paper set's ratios need scientific notation (1e6), the equal-gain set's alone
    would not (11.5): each column keeps one format over both blocks; and the row of a law
    the paper does not have keeps the columns: 'paper' as its source."""
    from reports.tables import table4_markdown

    md = table4_markdown(_case_frame({"paper": 2.0e6, "equal-gain": 11.5}))
    ratios = [ln.split(" | ")[2:] for ln in md.splitlines() if "| ours/paper |" in ln]
    assert len(ratios) == 6
    for cells in ratios:
        assert all("e" in c for c in cells), cells  # 1.15e1, not 11.5
    ctc = [ln for ln in md.splitlines() if ln.startswith("| CTC | paper |")]
    assert len(ctc) == 2  # one per set's block
    for ln in ctc:
        assert ln.count("|") == 9 and "| not in the paper |" in ln and "paper:" not in ln


def test_readme_and_deviations_give_the_six_joint_arms_divergence_times_alike():
    """The generated arm's runs with the paper's disturbance: one range of divergence
    times in the report's deviations and in the README (they said 0.6–3.1 s and 3 s)."""
    from reports.deviations import DEVIATIONS

    (row,) = [d for d in DEVIATIONS if d[0] == "Friction and external torque on another arm"]
    (said,) = re.findall(r"diverged within ([\d.]+–[\d.]+ s)", row[3])
    readme = re.sub(r"\s+", " ", (ROOT / "README.md").read_text(encoding="utf-8"))
    assert f"diverged every run within {said}" in readme


def test_the_uncertainty_figure_says_the_window_its_metrics_used(tmp_path, short_run,
                                                                  monkeypatch):
    """A 2.1 s uncertainty study: the figure's title gives the window of table4.csv's
    window_start_s/window_end_s (its metrics' samples), not Table 4's [2, 20] s."""
    import pandas as pd

    from reports import sweep_figures as SF

    csv = _sweep(tmp_path, {"NFTSMC2/paper": short_run})
    df = pd.read_csv(csv)
    df["studies"] = "paper_case,uncertainty"
    drawn = []
    monkeypatch.setattr(SF, "save", lambda fig, stem: drawn.append(fig) or [])
    SF.rmse_vs_scale(df, tmp_path / "x")
    (fig,) = drawn
    title = fig._suptitle.get_text()
    t0, t1 = df["window_start_s"].iloc[0], df["window_end_s"].iloc[0]
    assert t1 < 2.1 <= t0 + 0.1  # the metrics' window is the short run's: a test of its own
    assert title.startswith(f"RMSE over [{t0:g}, {t1:g}] s against"), title
    assert "20 s" not in title
    # the default run's metrics (samples from 2 s to the last step's start, 19.999 s): Table
    # 4's window, as the paper's figure caption says it
    drawn.clear()
    SF.rmse_vs_scale(df.assign(window_end_s=19.999), tmp_path / "y")
    assert drawn[0]._suptitle.get_text().startswith("RMSE over [2, 20] s against")


def test_the_report_caption_of_a_short_uncertainty_study(tmp_path, short_run):
    """The report's caption of the uncertainty figure gives the same window as its title."""
    import pandas as pd

    from reports.report import build_report

    csv = _sweep(tmp_path, {"NFTSMC2/paper": short_run})
    df = pd.read_csv(csv)
    df["studies"] = "paper_case,uncertainty"
    df.to_csv(csv, index=False)
    figs = tmp_path / "results/figures"
    figs.mkdir(parents=True)
    (figs / "rmse_vs_scale.png").write_bytes(b"png")  # embedded as is: any bytes do
    out = tmp_path / "report.html"
    build_report(table_csv=csv, figures_dir=figs,
                 provenance={"git_commit": "abc", "versions": {}, "host": "h"},
                 delta_rms={}, config={"results": "results", "studies": {}}, out_html=out)
    html = out.read_text(encoding="utf-8")
    i = html.index('<figure id="rmse-vs-scale">')
    block = _text(html[i:html.index("</figure>", i)])
    t0, t1 = df["window_start_s"].iloc[0], df["window_end_s"].iloc[0]
    assert f"RMSE over [{t0:g}, {t1:g}] s against the uncertainty scale" in block, block
    assert "20 s" not in block
