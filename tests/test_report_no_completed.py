"""A study whose runs all diverged (or were stopped) is drawn and reported, never a crash:
each sweep figure says 'no completed run: see Failed runs' when its study ran without a
completed run and 'Not run' when the config has no such study; Table 4 and the report list
the runs under Failed runs. The slow test runs the checkout's Snakefile on such a config."""

from __future__ import annotations

import io
import subprocess
import sys
import textwrap
from pathlib import Path

import pandas as pd
import pytest

from reports import sweep_figures as SF
from reports.pipeline import FXNTSMC_NOT_RUN
from tests.report_figures import figure_block, shown_figure_text

ROOT = Path(__file__).resolve().parents[1]

# table4.csv of a workflow whose one run diverged at 7 ms (its columns as the workflow
# writes them: no settle_s_, peak_tau_, chattering_ columns, since no run has metrics)
_DIVERGED_CSV = """\
law,params,ic,scale,rmse_ex,rmse_ey,rmse_ez,rmse_e1,rmse_e2,rmse_e3,sliding_bound_s,\
initial_error_1,initial_error_2,initial_error_3,status,reason,param_set,studies,path,\
initial_error_norm
NFTSMC2,paper,paper,0.2,,,,,,,,1.31,0.97,0.66,diverged,\
|dq| = 1509 rad/s exceeds max_velocity_rps = 1000 at t = 0.007 s,paper,STUDIES,\
runs/NFTSMC2/paper/paper/s0.2/run.mcap,1.76
"""


def _diverged(studies: str = "paper_case") -> pd.DataFrame:
    return pd.read_csv(io.StringIO(_DIVERGED_CSV.replace("STUDIES", f'"{studies}"')))


@pytest.fixture
def drawn(monkeypatch):
    """The figures as drawn: save() keeps the Figure object."""
    figs = []
    monkeypatch.setattr(SF, "save", lambda fig, stem: figs.append(fig) or [])
    yield figs
    import matplotlib.pyplot as plt

    for f in figs:
        plt.close(f)


def _texts(fig) -> str:
    out = [t.get_text() for t in fig.texts]
    for ax in fig.axes:
        out += [t.get_text() for t in ax.texts] + [ax.get_title()]
    if fig._suptitle is not None:
        out.append(fig._suptitle.get_text())
    return " ".join(out)


FIGURES = {"rmse_vs_scale": ("uncertainty", SF.rmse_vs_scale),
           "settle_vs_ic": ("initial_condition", SF.settle_vs_initial_error),
           "beta_sensitivity": ("beta", SF.beta_sensitivity)}


@pytest.mark.parametrize("name", sorted(FIGURES))
def test_a_study_without_completed_runs_says_so(drawn, name):
    study, draw = FIGURES[name]
    draw(_diverged(f"paper_case,{study}"), "x")
    (fig,) = drawn
    assert "no completed run: see Failed runs" in _texts(fig)
    assert not any(ax.lines or ax.collections for ax in fig.axes)  # no empty axes


@pytest.mark.parametrize("name", sorted(FIGURES))
def test_a_study_the_config_did_not_run_says_not_run(drawn, name):
    study, draw = FIGURES[name]
    draw(_diverged("paper_case"), "x")
    (fig,) = drawn
    assert f"Not run (the config has no `{study}` study)" in _texts(fig)


@pytest.mark.parametrize("name", sorted(FIGURES))
def test_an_empty_table_is_not_run(drawn, name):
    _, draw = FIGURES[name]
    draw(_diverged().iloc[0:0], "x")
    (fig,) = drawn
    assert "Not run" in _texts(fig)


def test_study_figures_step_writes_every_file(tmp_path):
    from reports.pipeline import study_figures_step

    csv = tmp_path / "table4.csv"
    _diverged("paper_case,initial_condition").to_csv(csv, index=False)
    study_figures_step(str(csv), str(tmp_path / "figures"), str(tmp_path / "log"))
    names = sorted(p.name for p in (tmp_path / "figures").iterdir())
    assert names == sorted(f"{n}.{e}" for n in FIGURES for e in ("png", "svg"))


def test_table4_md_keeps_a_diverged_reason_in_one_cell():
    """The reason '|dq| = ...' holds the Markdown cell separator: escaped, not split."""
    from reports.tables import table4_markdown

    md = table4_markdown(_diverged())
    (row,) = [ln for ln in md.splitlines() if ln.startswith("| NFTSMC2 | ours (paper)")]
    cells = [c for c in row.replace(r"\|", "").split("|") if c.strip()]
    assert len(cells) == 2 + 6, row  # law, source and one cell per column
    assert "diverged" in row and r"\|dq\|" in row


def test_the_report_of_a_study_that_all_diverged(tmp_path):
    from reports.report import build_report

    csv = tmp_path / "results/tables/table4.csv"
    csv.parent.mkdir(parents=True)
    _diverged().to_csv(csv, index=False)
    out = tmp_path / "results/report/report.html"
    build_report(table_csv=csv, figures_dir=tmp_path / "results/figures",
                 provenance={"git_commit": "abc", "versions": {}, "host": "h"},
                 delta_rms={}, config={"results": "results", "studies": {}}, out_html=out)
    html = out.read_text(encoding="utf-8")
    failed = html[html.index('<h2 id="failed">'):html.index('<h2 id="deviations">')]
    assert "NFTSMC2/paper/paper/s0.2" in failed and "diverged" in failed


# --- the whole workflow (the checkout's Snakefile) ------------------------------------------

def _workflow_config(tmp_path: Path, **defaults) -> Path:
    d = {"duration_s": 2.1, "step_s": 0.001, "substeps": 10, "plant": "pybullet",
         "via": "fmu", "disturbance_scale": 1000, **defaults}
    cfg = tmp_path / "div.yaml"
    cfg.write_text(textwrap.dedent(f"""\
        results: {tmp_path / 'res'}
        defaults: {d!r}
        gains: {{FxNTSMC: {{}}, NFTSMC1: {{}}, NFTSMC2: {{}}, CTC: {{}}}}
        initial_conditions: {{}}
        studies:
          paper_case: {{laws: [NFTSMC2], params: [paper], ics: [paper], scales: [0.2]}}
        """).replace("'", '"'))
    return cfg


@pytest.mark.slow
@pytest.mark.parametrize("defaults", [{"disturbance_scale": 1000}, {"step_s": 0.7}],
                         ids=["disturbance", "step"])
def test_a_workflow_whose_runs_all_stop_reports_them(tmp_path, defaults):
    cfg = _workflow_config(tmp_path, **defaults)
    res = subprocess.run(
        [sys.executable, "-m", "snakemake", "--cores", "1", "--configfile", str(cfg),
         "-s", str(ROOT / "Snakefile"), "-d", str(tmp_path / "wd"), "--quiet"],
        capture_output=True, text=True, cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-3000:]
    html = (tmp_path / "res/report/report.html").read_text(encoding="utf-8")
    failed = html[html.index('<h2 id="failed">'):html.index('<h2 id="deviations">')]
    assert "NFTSMC2/paper/paper/s0.2" in failed
    # each figure says what happened to it: the paper case's own figures that its one run
    # stopped, Figures 3-4 that FxNTSMC never ran, the sweeps that their studies never ran
    figs = tmp_path / "res/figures"
    for stem in ("fig5", "fig6", "fig7", "fig8"):
        assert shown_figure_text(html, figs, stem) == (
            "no completed run of NFTSMC2/paper to plot (see Failed runs)"), stem
    for stem in ("fig3", "fig4"):
        assert shown_figure_text(html, figs, stem) == FXNTSMC_NOT_RUN, stem
    for fig, study in (("rmse-vs-scale", "uncertainty"), ("settle-vs-ic", "initial_condition"),
                       ("beta-sensitivity", "beta")):
        block = " ".join(figure_block(html, fig).split())
        assert "<img" not in block and "no completed run" not in block, block
        assert f"Not run: this configuration has no <code>{study}</code> study." in block, block
    # nothing half-written: no temporary files left beside the outputs
    left = [p for p in (tmp_path / "res").rglob("*") if ".tmp" in p.name]
    assert not left, left


def test_a_verdict_claims_nothing_of_runs_that_do_not_exist():
    """No FxNTSMC run at all: the convergence verdict is not tested and its evidence does
    not say the (absent) runs stayed finite."""
    from reports.claims import UNKNOWN, claim_convergence

    v = claim_convergence(_diverged())
    assert v.verdict == UNKNOWN
    assert "stayed finite" not in v.evidence and "not tested" in v.evidence, v.evidence


@pytest.mark.parametrize("ran", [True, False], ids=["stopped", "not-run"])
def test_observer_figures_say_whether_fxntsmc_stopped_or_never_ran(tmp_path, monkeypatch, ran):
    from reports import figures as F
    from reports import pipeline

    drawn = {}
    monkeypatch.setattr(F, "save", lambda fig, stem: drawn.__setitem__(Path(stem).name, fig))
    monkeypatch.setattr(pipeline, "_completed", lambda path: False)
    mcaps = {"NFTSMC2/paper": "n.mcap", **({"FxNTSMC/paper": "f.mcap"} if ran else {})}
    pipeline.paper_figures_step(mcaps, str(tmp_path), str(tmp_path / "log"))
    for name in ("fig3", "fig4"):
        text = _texts(drawn[name])
        if ran:
            assert "no completed run of FxNTSMC/paper" in text and "Failed runs" in text
        else:
            assert "not run" in text and "Failed runs" not in text, text
    assert "NFTSMC2/paper" in _texts(drawn["fig5"])
