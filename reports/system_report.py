"""The paper case as a standard FMI system (the `fmi_system` study): its table and report rows.

    system_table_step({"FxNTSMC/paper/fmu": "results/system/FxNTSMC/paper/fmu.metrics.json",
                       ...}, csv, md, log)       # results/system/system.csv, system.md
    section = system_section(config, table4_df)   # the report's block (None: not run)

Per law and set of the study, four runs of the same closed loop, each recorded like any run:
    master      our master (`fxsmc run --plant reference --via fmu`), the reference
    fmu         the system FMU under fmpy.simulate_fmu (fmpy's container schedules the FMUs)
    ssp         the .ssp in its connection order with fmpy's FMU classes
                (`fxsmc system run X.ssp --schedule ordered`): the system FMU's schedule
    ssp-jacobi  the .ssp under fmpy's simulate_ssp (`--schedule jacobi`): every connection
                one step late, all 0.0 before the first step
system.csv: law, params, via, status, the Table 4 RMSE columns (m, rad), and `rel_diff`,
the largest relative difference to `master` over every Table 4 metric of `fxsmc metrics`
(RMSE, settling time, peak torque, chattering, observer RMSE; per joint), and `rel_diff_key`,
the metric it is (empty for master).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pandas as pd

from filerules import append_log, atomic_write_text
from reports.paper_values import TABLE4_COLUMNS, TABLE4_UNITS
from reports.tables import fmt_number

VIAS = ("master", "fmu", "ssp", "ssp-jacobi")
VIA_LABELS = {"master": "our master, reference plant", "fmu": "system FMU (fmpy)",
              "ssp": "SSP, connection order", "ssp-jacobi": "SSP, fmpy's simulate_ssp (Jacobi)"}
METRIC_KEYS = ("rmse_ex", "rmse_ey", "rmse_ez", "rmse_e1", "rmse_e2", "rmse_e3", "settle_s",
               "peak_tau", "chattering", "observer_rmse")
STUDY = "fmi_system"


def _flat(m: dict) -> dict[str, float | None]:
    out: dict[str, float | None] = {}
    for k in METRIC_KEYS:
        v = m.get(k)
        if isinstance(v, list):
            out.update({f"{k}[{i + 1}]": x for i, x in enumerate(v)})
        else:
            out[k] = v
    return out


def relative_differences(ref: dict, got: dict) -> dict[str, float]:
    """{metric: |got - ref| / |ref|} over METRIC_KEYS (per joint); a value one of the two
    lacks (a settling time never reached, a diverged run) counts as inf, both lacking as 0."""
    a, b = _flat(ref), _flat(got)
    out = {}
    for k, r in a.items():
        g = b.get(k)
        if r is None or g is None:
            out[k] = 0.0 if r == g else math.inf
        else:
            out[k] = abs(g - r) / abs(r) if r else abs(g - r)
    return out


def worst_difference(ref: dict, got: dict) -> tuple[str, float]:
    """(metric, its relative difference) of the metric where `got` is farthest from `ref`
    (`relative_differences`; the first such metric in METRIC_KEYS order on a tie)."""
    diff = relative_differences(ref, got)
    worst = max(diff, key=diff.get)
    return worst, diff[worst]


def system_table(metrics: dict[str, dict]) -> pd.DataFrame:
    """Rows of system.csv from {"<law>/<set>/<via>": metrics dict}."""
    rows = []
    def order(key: str):
        case, via = key.rsplit("/", 1)
        return case, VIAS.index(via)

    for key in sorted(metrics, key=order):
        law, pset, via = key.split("/")
        m = metrics[key]
        row = {"law": law, "params": pset, "via": via, "status": m.get("status")}
        row.update({c: m.get(c) for c in TABLE4_COLUMNS})
        ref = metrics.get(f"{law}/{pset}/master")
        if via != "master" and ref is not None:
            worst, value = worst_difference(ref, m)
            row.update(rel_diff=value, rel_diff_key=worst)
        else:
            row.update(rel_diff=None, rel_diff_key="")
        rows.append(row)
    return pd.DataFrame(rows)


def system_table_step(metrics_files: dict[str, str], csv: str, md: str, log: str) -> None:
    metrics = {k: json.loads(Path(p).read_text(encoding="utf-8"))
               for k, p in metrics_files.items()}
    df = system_table(metrics)
    atomic_write_text(csv, df.to_csv(index=False))
    header = ["law", "params", "via", *[f"{c} [{u}]" for c, u in zip(TABLE4_COLUMNS,
                                                                     TABLE4_UNITS, strict=True)],
              "worst difference to master"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for _, r in df.iterrows():
        lines.append("| " + " | ".join([r["law"], r["params"], r["via"],
                                        *[fmt_number(r[c]) for c in TABLE4_COLUMNS],
                                        _diff_text(r)]) + " |")
    atomic_write_text(md, "\n".join(lines) + "\n")
    append_log(log, f"wrote {csv} and {md} ({len(df)} rows)")


def _diff_text(r) -> str:
    v = r.get("rel_diff")
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "—"
    return f"{100 * float(v):.3g} % ({r['rel_diff_key']})"


def system_section(config: dict, table4: pd.DataFrame) -> dict | None:
    """The report's context for its FMI-system block: Table 4's row of our master (PyBullet)
    and the four system runs per law and set, or None if the study's table is not there."""
    if STUDY not in (config.get("studies") or {}):
        return None
    csv = Path(config.get("results", "results")) / "system" / "system.csv"
    if not csv.is_file():
        return None
    from reports.tables import in_study

    df = pd.read_csv(csv, keep_default_na=True)
    # Table 4 is the paper_case study; a config without it has the study's own master runs
    case = in_study(table4, "paper_case")
    if case.empty:
        case = in_study(table4, STUDY)
    rows = []
    for (law, pset), group in df.groupby(["law", "params"], sort=False):
        t4 = case[(case["law"] == law) & (case["param_set"] == pset)] if not case.empty else case
        if not t4.empty:
            r = t4.iloc[0]
            rows.append({"law": law, "params": pset, "source": "Table 4: our master, PyBullet",
                         "values": [fmt_number(r[c]) for c in TABLE4_COLUMNS], "diff": "",
                         "cls": "paper"})
        for _, r in group.iterrows():
            rows.append({"law": law, "params": pset, "source": VIA_LABELS.get(r["via"], r["via"]),
                         "values": [fmt_number(r[c]) for c in TABLE4_COLUMNS],
                         "diff": "" if r["via"] == "master" else _diff_text(r),
                         "cls": f"system-{r['via']}"})
    return {"rows": rows, "header": [f"RMSE({c[5:]}) [{u}]" for c, u in
                                     zip(TABLE4_COLUMNS, TABLE4_UNITS, strict=True)],
            "results": str(csv.parent)}
