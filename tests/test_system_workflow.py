"""The `fmi_system` study end to end (workflows/rules/system.smk) on one short case.

Default suite: the table's arithmetic. `-m slow` (about 30 s; CI runs it, as the study is in
the default config and shares the simulate script with the runs): Snakemake builds the law FMU,
the .ssp and the system FMU (artifacts in results/system/<law>/<set>/), runs them under
fmpy and our master on the same plant model, writes results/system/system.csv; the report's
block shows those rows beside Table 4.
"""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pandas as pd
import pytest
import yaml

from reports.system_report import VIAS, system_section

REPO = Path(__file__).resolve().parents[1]


def _metrics(scale: float, status: str = "completed") -> dict:
    m = {k: [scale * (i + 1) for i in range(3)] for k in ("settle_s", "peak_tau", "chattering")}
    m.update({k: scale * 1e-3 for k in ("rmse_ex", "rmse_ey", "rmse_ez", "rmse_e1",
                                         "rmse_e2", "rmse_e3")})
    m.update(observer_rmse=[None] * 3, status=status)
    return m


def test_system_table_gives_each_run_its_worst_difference_to_our_master(tmp_path):
    from reports.system_report import system_table_step

    runs = {"master": _metrics(1.0), "fmu": _metrics(1.001), "ssp": _metrics(1.0),
            "ssp-jacobi": _metrics(1.5)}
    runs["ssp"]["chattering"] = [1.0, 2.0, 3.3]          # one metric off by 10 %
    files = {}
    for via, m in runs.items():
        (tmp_path / f"{via}.json").write_text(__import__("json").dumps(m))
        files[f"NFTSMC1/paper/{via}"] = str(tmp_path / f"{via}.json")
    system_table_step(dict(reversed(files.items())), tmp_path / "s.csv", tmp_path / "s.md",
                      tmp_path / "log")
    df = pd.read_csv(tmp_path / "s.csv")
    assert list(df["via"]) == list(VIAS)                 # master first, whatever the order
    got = dict(zip(df["via"], zip(df["rel_diff"], df["rel_diff_key"], strict=True),
                   strict=True))
    assert df[["rel_diff", "rel_diff_key"]].iloc[0].isna().all()      # master
    assert got["fmu"][0] == pytest.approx(0.001) and got["ssp"][1] == "chattering[3]"
    assert got["ssp"][0] == pytest.approx(0.1) and got["ssp-jacobi"][0] == pytest.approx(0.5)
    assert "10 % (chattering[3])" in (tmp_path / "s.md").read_text()


@pytest.fixture(scope="module")
def workflow_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("fmi_system")
    cfg = yaml.safe_load((REPO / "workflows/smoke.yaml").read_text())
    cfg["results"] = "results"  # the smoke config's own folder is results/smoke
    cfg["studies"] = {"fmi_system": {"laws": ["NFTSMC2"], "params": ["paper"],
                                     "ics": ["paper"], "scales": [0.2]}}
    cfg_path = tmp / "cfg.yaml"
    cfg_path.write_text(yaml.safe_dump(cfg))
    cmd = [sys.executable, "-m", "snakemake", "--snakefile", str(REPO / "Snakefile"),
           "--directory", str(tmp), "--configfile", str(cfg_path), "--cores", "2",
           "results/system/system.csv", "results/tables/table4.csv"]
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp,
                       env=dict(os.environ, PYTHONPATH=str(REPO)))
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    return tmp, cfg


@pytest.mark.slow
def test_the_study_ships_the_ssp_and_the_system_fmu_and_a_row_per_run(workflow_run):
    tmp, _ = workflow_run
    case = tmp / "results/system/NFTSMC2/paper"
    for name in ("NFTSMC2.ssp", "NFTSMC2-system.fmu"):
        assert zipfile.is_zipfile(case / name), name
    df = pd.read_csv(tmp / "results/system/system.csv")
    assert list(df["via"]) == list(VIAS)
    assert (df["status"] == "completed").all()
    # the system FMU and the ordered SSP run are our schedule: within 2 % of our master
    for via in ("fmu", "ssp"):
        assert df.loc[df["via"] == via, "rel_diff"].item() <= 0.02, via
    # fmpy's Jacobi loop is one step late: measured, not bounded (reported in the table)
    assert df.loc[df["via"] == "ssp-jacobi", "rel_diff"].item() > 0.0


@pytest.mark.slow
def test_report_block_shows_the_rows_beside_table4(workflow_run):
    tmp, cfg = workflow_run
    table4 = pd.read_csv(tmp / "results/tables/table4.csv")
    cwd = os.getcwd()
    os.chdir(tmp)                       # the config's results path is relative to the run
    try:
        section = system_section(cfg | {"studies": {"fmi_system": {}}}, table4)
    finally:
        os.chdir(cwd)
    sources = [r["source"] for r in section["rows"]]
    assert sources[0].startswith("Table 4") and len(sources) == 5
    assert all(r["diff"].endswith(")") for r in section["rows"][2:])
    assert system_section({"studies": {"paper_case": {}}}, table4) is None


def test_the_report_shows_the_block_beside_table4_only_when_the_study_ran(tmp_path):
    from reports.report import build_report
    from reports.system_report import system_table_step
    from tests.test_report import write_sweep

    sweep = write_sweep(tmp_path)
    files = {}
    for via, scale in (("master", 1.0), ("fmu", 1.001), ("ssp", 1.001), ("ssp-jacobi", 2.0)):
        path = tmp_path / f"{via}.json"
        path.write_text(__import__("json").dumps(_metrics(scale)))
        files[f"NFTSMC1/paper/{via}"] = str(path)
    results = tmp_path / "results"
    system_table_step(files, results / "system/system.csv", results / "system/system.md",
                      tmp_path / "log")

    def render(studies):
        out = tmp_path / "report.html"
        build_report(table_csv=sweep["csv"], figures_dir=sweep["figures"],
                     provenance={"git_commit": "abc", "versions": {}, "host": "h"},
                     delta_rms={f"{p}/{i}": 2.0 for p in ("paper", "equal-gain")
                                for i in (1, 2, 3)},
                     config={"results": str(results), "studies": studies}, out_html=out)
        return out.read_text(encoding="utf-8")

    html = render({"paper_case": {}, "fmi_system": {}})
    block = html[html.index('id="fmi-system"'):html.index('id="figures"')]
    assert block.count("<tr class=") == 5          # Table 4's row, then the four runs
    assert "Table 4: our master, PyBullet" in block and "system FMU (fmpy)" in block
    assert "100 % (" in block and "0.1 % (" in block  # Jacobi x2, the FMU +0.1 %
    assert "To run them elsewhere" in block
    assert 'id="fmi-system"' not in render({"paper_case": {}})
