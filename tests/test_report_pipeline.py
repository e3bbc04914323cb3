"""The report side reads recordings only: the gains, the reference and the initial errors
come from each recording; nothing in reports/ simulates or imports plant or fmus."""

from __future__ import annotations

import ast
import json
import math
from pathlib import Path

import numpy as np
import pytest

from controllers import bounds
from cosim.loop import simulate, write_run
from cosim.scenario import Scenario
from plant.trajectory import PAPER_INITIAL_STATE_RAD as PAPER_Q0_RAD
from reports.metrics import metrics_from_mcap as _metrics
from reports.tables import table4_frame

REPO = Path(__file__).resolve().parents[1]
HOST = {"hostname": "test", "wall_clock_utc": "fixed"}


def metrics_from_mcap(path, window=(0.01, 0.05)):
    return _metrics(path, window)  # the recordings here are 50 ms long


def _imports(path: Path) -> set[str]:
    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            out.add(node.module)
    return out


# What reports may read from the layers below: recordings and their labels, the laws'
# names and parameter rules, and the file rules (the bottom package `filerules`). Nothing
# that builds or simulates: no plant, no FMU, no loop, no master, no scenario runner.
READ_ONLY_IMPORTS = ("cosim.recording", "cosim.labels", "controllers", "filerules")


def _simulates(module: str) -> bool:
    top = module.split(".")[0]
    if top in {"plant", "fmus"}:
        return True
    if top in {"cosim", "controllers", "filerules"}:
        return not any(module == ok or module.startswith(ok + ".") for ok in READ_ONLY_IMPORTS)
    return False


def test_reports_read_recordings_and_do_not_simulate():
    """Every import in reports/, at any depth of a function: `import plant.trajectory` in a
    step (as the reference used to be recomputed), `from cosim.loop import simulate` or
    `from plant.files import ...` (where the file rules used to live) is caught here."""
    bad = {str(p.relative_to(REPO)): sorted(m for m in _imports(p) if _simulates(m))
           for p in sorted((REPO / "reports").rglob("*.py"))}
    assert not {k: v for k, v in bad.items() if v}
    assert not (REPO / "reports/steps.py").exists()  # no `steps.py` in reports


@pytest.mark.parametrize("module, simulates", [
    ("plant.trajectory", True), ("plant.files", True), ("fmus.build", True),
    ("cosim.loop", True), ("cosim.master", True), ("cosim.scenario", True),
    ("cosim.recording", False), ("cosim.recording.robot", False), ("cosim.labels", False),
    ("cosim.labelsx", True), ("controllers.params", False), ("filerules", False),
    ("numpy", False),
])
def test_the_read_only_rule_itself(module, simulates):
    assert _simulates(module) is simulates


def _record(tmp_path, name, **kw) -> Path:
    scenario = Scenario(via="python", duration_s=0.05, **kw)
    return write_run(simulate(scenario, progress=False), tmp_path / f"{name}.mcap", host=HOST)


def test_the_bound_follows_the_recorded_gains(tmp_path):
    """Eq. 23's bound in the metrics comes from the recording's scenario (named set plus
    overrides of Gamma, q, eta), computed here from the same constants given by hand."""
    paper = metrics_from_mcap(_record(tmp_path, "paper", law="FxNTSMC"))
    tuned = metrics_from_mcap(_record(tmp_path, "tuned", law="FxNTSMC",
                                      param_overrides={"Gamma": 0.8, "q": 5.0, "eta": 7.0}))
    base = metrics_from_mcap(_record(tmp_path, "base", law="NFTSMC1"))
    assert paper["sliding_bound_s"] == pytest.approx(bounds.sliding_time_bound([0.4] * 3, 3, 5))
    assert tuned["sliding_bound_s"] == pytest.approx(bounds.sliding_time_bound([0.8] * 3, 5, 7))
    assert abs(tuned["sliding_bound_s"] - paper["sliding_bound_s"]) > 0.1
    assert base["sliding_bound_s"] is None


def test_the_initial_error_is_read_from_the_recording(tmp_path):
    """e1(0) = q(0) - q_d(0) from the first samples; checked against p(0) and the
    reference's own p_d(0) (the test may use plant; the report code may not)."""
    from plant.trajectory import paper_reference

    m = metrics_from_mcap(_record(tmp_path, "run", law="NFTSMC2"))
    expected = np.array(PAPER_Q0_RAD) - paper_reference().on_path_initial_state()
    assert np.allclose(m["initial_error"], expected, atol=1e-12)


def _as_results(tmp_path, runs: dict[str, dict]) -> list[Path]:
    """Write metrics dicts where the workflow puts them: runs/<law>/<params>/<ic>/s<s>/."""
    files = []
    for key, m in runs.items():
        path = tmp_path / "results/runs" / key / "metrics.json"
        path.parent.mkdir(parents=True)
        path.write_text(json.dumps(m))
        files.append(path)
    return files


def test_the_table_carries_bound_and_initial_error_norm(tmp_path):
    tuned = metrics_from_mcap(_record(tmp_path, "tuned", law="FxNTSMC",
                                      param_overrides={"Gamma": 0.8}))
    files = _as_results(tmp_path, {"FxNTSMC/paper-Gamma0.8/paper/s0.2": tuned})
    df = table4_frame(files)
    r = df.iloc[0]
    assert r["sliding_bound_s"] == pytest.approx(bounds.sliding_time_bound([0.8] * 3, 3, 5))
    assert r["initial_error_norm"] == pytest.approx(math.hypot(*tuned["initial_error"]))
    assert (r["params"], r["param_set"]) == ("paper-Gamma0.8", "paper")


def test_a_two_joint_recording_gives_two_joints_everywhere(tmp_path):
    from reports.pipeline import _delta_rms

    path = _record(tmp_path, "arm2", law="FxNTSMC", robot="arm2", reference="joint-sine",
                   ic="on-path", disturbance_scale=0.0)
    m = metrics_from_mcap(path)
    assert "rmse_e3" not in m and len(m["settle_s"]) == 2 == len(m["initial_error"])
    assert m["sliding_bound_s"] == pytest.approx(bounds.sliding_time_bound([0.4] * 2, 3, 5))
    df = table4_frame(_as_results(tmp_path, {"FxNTSMC/paper/on-path/s0.2": m}))
    assert [c for c in df.columns if c.startswith("settle_s_")] == ["settle_s_1", "settle_s_2"]
    assert sorted(_delta_rms({"FxNTSMC/paper": str(path)}, (0.01, 0.05))) == [
        "paper/1", "paper/2"]


def test_the_figures_title_names_a_laws_overrides(tmp_path):
    """issue 25, item 2: with gains NFTSMC2 K2 = 6 the figures of the paper set said "paper
    gains (Table 3)"; their title now names the law and its label, read from the
    recordings, as Table 4 names the run."""
    from reports.figures import SET_TITLES
    from reports.pipeline import set_title

    fx = _record(tmp_path, "fx", law="FxNTSMC")
    k2 = _record(tmp_path, "k2", law="NFTSMC2", param_overrides={"K2": 6.0})
    plain = _record(tmp_path, "n2", law="NFTSMC2")
    assert set_title("paper", {"FxNTSMC/paper": fx, "NFTSMC2/paper": k2}) == (
        f"{SET_TITLES['paper']}; NFTSMC2: paper-K26")
    assert set_title("paper", {"FxNTSMC/paper": fx, "NFTSMC2/paper": plain}) == (
        SET_TITLES["paper"])


# table4.csv's columns as they stood before the window columns were added (2026-12-21): a
# script that reads them by position keeps working; new columns come after them
TABLE4_CSV_COLUMNS_BEFORE_WINDOW = (
    "law,params,ic,scale,rmse_ex,rmse_ey,rmse_ez,rmse_e1,rmse_e2,rmse_e3,sliding_bound_s,"
    "settle_s_1,settle_s_2,settle_s_3,peak_tau_1,peak_tau_2,peak_tau_3,chattering_1,"
    "chattering_2,chattering_3,observer_rmse_1,observer_rmse_2,observer_rmse_3,"
    "initial_error_1,initial_error_2,initial_error_3,status,reason,param_set,studies,path,"
    "initial_error_norm,paper_ratio_rmse_ex,paper_ratio_rmse_ey,paper_ratio_rmse_ez,"
    "paper_ratio_rmse_e1,paper_ratio_rmse_e2,paper_ratio_rmse_e3").split(",")


def test_table4_csv_keeps_its_columns_in_place_and_adds_the_window_last(tmp_path):
    m = metrics_from_mcap(_record(tmp_path, "run", law="FxNTSMC"))
    df = table4_frame(_as_results(tmp_path, {"FxNTSMC/paper/paper/s0.2": m}))
    cols = list(df.columns)
    assert cols[:len(TABLE4_CSV_COLUMNS_BEFORE_WINDOW)] == TABLE4_CSV_COLUMNS_BEFORE_WINDOW
    assert cols[len(TABLE4_CSV_COLUMNS_BEFORE_WINDOW):] == ["window_start_s", "window_end_s"]
    assert (df.iloc[0]["window_start_s"], df.iloc[0]["window_end_s"]) == tuple(m["window_s"])
