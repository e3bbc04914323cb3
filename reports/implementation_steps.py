"""The `implementation` study's workflow step that reads (workflows/scripts/implementation.py):

    implementation_step(rows, csv, md, delay_csv, outdir, log, config)

from the study's metrics files (`rows`: cosim.implementation.study_rows) to
results/tables/implementation.csv and .md (reports.implementation), the d = 1 run against
the centre on every `fxsmc metrics` value, per plant, and on the reference plant beside the
FMI system's Jacobi run (implementation_delay.csv, for the report's explanation of the
Jacobi master's result) and the figures
results/figures/implementation_<axis>.png/.svg (reports.implementation_figures).
"""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from filerules import append_log, atomic_write_text
from reports.implementation import axis_labels, implementation_frame, implementation_markdown

# one row per law, set, plant and metric: d0, d1 (and jacobi) are runs on that one plant
DELAY_COLUMNS = ["law", "params", "metric", "d0", "d1", "rel_diff", "plant", "jacobi",
                 "jacobi_vs_d0", "jacobi_vs_d1"]


def _read(path: str) -> dict:
    return json.loads(Path(path).read_text(encoding="utf-8"))


def delay_frame(rows: list[dict], reference: dict | str | None = None) -> pd.DataFrame:
    """Per law and set, per plant: every metric of `fxsmc metrics` (per joint) at d = 0 and
    d = 1 and |d1 - d0| / |d0| (reports.system_report's relative_differences: a value one
    run lacks counts as inf), all three on one plant.

    `rows`: the study's (cosim.implementation.study_rows), on the study's plant (PyBullet
    by default); no Jacobi run there (jacobi columns empty). `reference`
    (cosim.implementation.reference_delay_cases without "scenario", or that as JSON):
    per case the metrics files of d = 0, d = 1 and the FMI system's Jacobi run
    (ssp-jacobi), all on the RK4 reference plant: rows with plant "reference", `jacobi` and
    its differences to each, |jacobi - d0| / |d0| and |jacobi - d1| / |d1|."""
    from reports.system_report import _flat, relative_differences

    runs: dict[tuple[str, str, str], dict] = {}
    for r in rows:
        if r["axis"] == "delay_steps" and r["value"] in (0, 1):
            runs.setdefault((r["law"], r["set"], r.get("plant", "pybullet")), {})[
                int(r["value"])] = _read(r["metrics"])
    if isinstance(reference, str):
        reference = json.loads(reference)
    for c in (reference or {}).values():
        # the reference runs replace the study's own there (a study on that plant: the same
        # files, cosim.implementation.reference_delay_cases)
        runs[(c["law"], c["set"], "reference")] = {
            0: _read(c["d0"]), 1: _read(c["d1"]), "jacobi": _read(c["jacobi"])}
    out = []
    for (law, pset, plant), by_d in runs.items():
        if not {0, 1} <= set(by_d):
            continue
        a, b = _flat(by_d[0]), _flat(by_d[1])
        jac = by_d.get("jacobi")
        j = _flat(jac) if jac is not None else {}
        vs0 = relative_differences(by_d[0], jac) if jac is not None else {}
        vs1 = relative_differences(by_d[1], jac) if jac is not None else {}
        for key, rel in relative_differences(by_d[0], by_d[1]).items():
            out.append({"law": law, "params": pset, "metric": key, "d0": a.get(key),
                        "d1": b.get(key), "rel_diff": rel, "plant": plant,
                        "jacobi": j.get(key), "jacobi_vs_d0": vs0.get(key),
                        "jacobi_vs_d1": vs1.get(key)})
    return pd.DataFrame(out, columns=DELAY_COLUMNS)


def implementation_step(rows: list[dict] | str, csv: str, md: str, delay_csv: str,
                        outdir: str, log: str, config: dict | None = None,
                        reference: dict | str | None = None) -> None:
    """rows: cosim.implementation.study_rows (or that list as JSON text, as the rule
    passes it); config: the workflow's, for its `figures: {dpi: N}` and the study's centre
    (the intro of implementation.md, the figures' x labels); reference: the
    same-plant runs of the Jacobi comparison (`delay_frame`)."""
    from reports.figures import configure
    from reports.implementation_figures import all_figures

    configure(config)
    if isinstance(rows, str):
        rows = json.loads(rows)
    df = implementation_frame(rows)
    atomic_write_text(csv, df.to_csv(index=False))
    from reports.implementation_report import intro

    described = config and ((config.get("studies") or {}).get("implementation"))
    atomic_write_text(md, implementation_markdown(df, intro(config, df) if described else None))
    atomic_write_text(delay_csv, delay_frame(rows, reference).to_csv(index=False))
    written = all_figures(df, outdir, axis_labels(config if described else None, df))
    stopped = int((df["status"] != "completed").sum()) if len(df) else 0
    append_log(log, f"{len(df)} (run, axis) rows ({stopped} not completed) -> {csv}, {md}, "
                    f"{delay_csv}; {len(written)} figure files -> {outdir}")
