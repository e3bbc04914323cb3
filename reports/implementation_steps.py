"""The `implementation` study's workflow step that reads (workflows/scripts/implementation.py):

    implementation_step(rows, csv, md, delay_csv, outdir, log, config)

from the study's metrics files (`rows`: cosim.implementation.study_rows) to
results/tables/implementation.csv and .md (reports.implementation), the d = 1 run against
the centre on every `fxsmc metrics` value (implementation_delay.csv, for the report's
explanation of the Jacobi master's result) and the figures
results/figures/implementation_<axis>.png/.svg (reports.implementation_figures).
"""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from filerules import append_log, atomic_write_text
from reports.implementation import implementation_frame, implementation_markdown

DELAY_COLUMNS = ["law", "params", "metric", "d0", "d1", "rel_diff"]


def delay_frame(rows: list[dict]) -> pd.DataFrame:
    """Per law and set with both runs on the delay axis: every metric of `fxsmc metrics`
    (per joint) at d = 0 and d = 1 and |d1 - d0| / |d0| (reports.system_report's
    relative_differences: a value one run lacks counts as inf)."""
    from reports.system_report import _flat, relative_differences

    runs: dict[tuple[str, str], dict[int, dict]] = {}
    for r in rows:
        if r["axis"] == "delay_steps" and r["value"] in (0, 1):
            m = json.loads(Path(r["metrics"]).read_text(encoding="utf-8"))
            runs.setdefault((r["law"], r["set"]), {})[int(r["value"])] = m
    out = []
    for (law, pset), by_d in runs.items():
        if set(by_d) != {0, 1}:
            continue
        a, b = _flat(by_d[0]), _flat(by_d[1])
        for key, rel in relative_differences(by_d[0], by_d[1]).items():
            out.append({"law": law, "params": pset, "metric": key, "d0": a.get(key),
                        "d1": b.get(key), "rel_diff": rel})
    return pd.DataFrame(out, columns=DELAY_COLUMNS)


def implementation_step(rows: list[dict] | str, csv: str, md: str, delay_csv: str,
                        outdir: str, log: str, config: dict | None = None) -> None:
    """rows: cosim.implementation.study_rows (or that list as JSON text, as the rule
    passes it); config: the workflow's, for its `figures: {dpi: N}`."""
    from reports.figures import configure
    from reports.implementation_figures import all_figures

    configure(config)
    if isinstance(rows, str):
        rows = json.loads(rows)
    df = implementation_frame(rows)
    atomic_write_text(csv, df.to_csv(index=False))
    atomic_write_text(md, implementation_markdown(df))
    atomic_write_text(delay_csv, delay_frame(rows).to_csv(index=False))
    written = all_figures(df, outdir)
    stopped = int((df["status"] != "completed").sum()) if len(df) else 0
    append_log(log, f"{len(df)} (run, axis) rows ({stopped} not completed) -> {csv}, {md}, "
                    f"{delay_csv}; {len(written)} figure files -> {outdir}")
