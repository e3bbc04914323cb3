"""What the paper case ran, in words: the scenario of its recordings and the window its
metrics used, for the headings of Table 4 (table4.md and the report). A config other than
the default (a 2.1 s run, another plant) gets its own words, and when its window is not
Table 4's [2, 20] s a warning that the ratios to the paper compare different windows."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from reports.metrics import TABLE4_WINDOW_S

# The paper's p(0) (the `paper` initial condition, Section 4), as the heading writes it.
PAPER_IC = {"md": "p(0) = (-1.6, -1, -0.5) rad", "html": "p(0) = (−1.6, −1, −0.5) rad"}
PLANTS = {"pybullet": "PyBullet", "reference": "RK4 reference"}


@dataclass(frozen=True)
class CaseLabels:
    """The paper case's words. window: Table 4's window as this case used it, [t0, t1] s
    (None: not known); table4_window: whether it is the paper's [2, 20] s; md_line and
    html_line: the scenario sentence ("Paper case: s = 0.2, ..."); warning: the line that
    says the ratios compare different windows (None when they do not)."""

    window: tuple[float, float] | None
    table4_window: bool
    md_line: str
    html_line: str
    warning: str | None

    @property
    def window_text(self) -> str:
        w = self.window or TABLE4_WINDOW_S
        return f"[{w[0]:g}, {w[1]:g}] s"


def _scenarios(case: pd.DataFrame, results_dir: str | Path | None) -> list[dict]:
    """The recorded scenario of each paper-case run whose recording is there: at its path in
    table4.csv (relative to the workflow's directory), else at the same runs/... under
    `results_dir` (the folder that holds tables/table4.csv, read from elsewhere)."""
    from cosim.recording import read_metadata

    out = []
    for path in case.get("path", pd.Series(dtype=str)).dropna():
        path = Path(path)
        if not path.is_file() and results_dir is not None and "runs" in path.parts:
            at = len(path.parts) - 1 - path.parts[::-1].index("runs")
            path = Path(results_dir).joinpath(*path.parts[at:])
        if path.is_file():
            out.append(read_metadata(path)["fxsmc.run"]["scenario"])
    return out


def _one(scenarios: list[dict], key: str):
    """The value the runs share (the distinct values joined by ' or ' when they differ)."""
    vals = list(dict.fromkeys(s.get(key) for s in scenarios))
    return vals[0] if len(vals) == 1 else " or ".join(f"{v:g}" if isinstance(v, float)
                                                       else str(v) for v in vals)


def _window(case: pd.DataFrame, duration) -> tuple[float, float] | None:
    """Table 4's window as the case's completed runs used it: the metrics' own [t0, t1]
    (the samples of the steps that start in it: t1 is the last step's start), shown as the
    time span they cover, [2, min(20, duration)] s, or the short run's fallback [0.2 D, D]."""
    done = case[case["status"] == "completed"]
    if "window_start_s" not in done or done["window_start_s"].dropna().empty:
        if isinstance(duration, float) and math.isfinite(duration):
            return (TABLE4_WINDOW_S[0], min(TABLE4_WINDOW_S[1], duration)) if (
                duration > TABLE4_WINDOW_S[0]) else None
        return None
    t0 = float(done["window_start_s"].dropna().min())
    t1 = float(done["window_end_s"].dropna().max())
    if isinstance(duration, float) and math.isfinite(duration):
        return (t0, min(TABLE4_WINDOW_S[1], duration) if t0 == TABLE4_WINDOW_S[0]
                else duration)
    # no recording to read the duration from: the last sample's start, one 1 ms step short
    if t0 == TABLE4_WINDOW_S[0] and TABLE4_WINDOW_S[1] - 1.001e-3 <= t1:
        return TABLE4_WINDOW_S
    return (t0, t1)


def metrics_window_text(rows: pd.DataFrame) -> str:
    """'[t0, t1] s': the window the completed rows' metrics used (table4.csv's
    window_start_s/window_end_s, no recording read: `_window` without a duration), Table
    4's [2, 20] s when they do not say."""
    w = _window(rows, None) or TABLE4_WINDOW_S
    return f"[{w[0]:g}, {w[1]:g}] s"


def case_labels(case: pd.DataFrame, results_dir: str | Path | None = None) -> CaseLabels:
    """The paper case's labels from table4.csv's paper-case rows (`reports.tables.in_study`
    of "paper_case") and their recordings (results_dir: see `_scenarios`)."""
    if case.empty:
        line = "Paper case: not run (the config has no `paper_case` study)."
        return CaseLabels(None, False, line, line, None)
    sc = _scenarios(case, results_dir)
    scale = _one(sc, "uncertainty_scale") if sc else _one(
        [{"s": float(v)} for v in case["scale"]], "s")
    duration = _one(sc, "duration_s") if sc else None
    window = _window(case, duration)
    parts_md, parts_html = [f"s = {scale:g}" if isinstance(scale, float) else f"s = {scale}"], []
    ics = list(dict.fromkeys(case["ic"]))
    custom_ic = sc and any(s.get("q0_rad") is not None or s.get("dq0_rps") is not None
                           for s in sc)
    if ics == ["paper"] and not custom_ic:
        parts_md.append(PAPER_IC["md"])
        parts_html = [parts_md[0], PAPER_IC["html"], "ṗ(0) = 0"]
    else:
        parts_md.append("initial condition " + ", ".join(f"`{i}`" for i in ics))
        parts_html = list(parts_md)
    extra_md, extra_html = [], []
    if sc:
        dur = f"{duration:g} s" if isinstance(duration, float) else f"{duration} s"
        step = _one(sc, "step_s")
        h = f"h = {1000 * step:g} ms" if isinstance(step, float) else f"h = {step} s"
        plant, sub = _one(sc, "plant"), _one(sc, "substeps")
        plant_text = f"{PLANTS.get(plant, plant)} plant with {sub} substeps"
        extra_md = [dur, h] + ([] if (plant, sub) == ("pybullet", 10) else [plant_text])
        extra_html = [dur, h, plant_text]
        for key, default, text in (
                ("disturbance_scale", 1.0, "disturbance × {}"),
                ("ik_branch", "nearest", "IK branch {}"),
                ("reference", "circle", "reference {}"), ("robot", "arm3", "robot {}")):
            v = _one(sc, key)
            if v is not None and v != default:
                said = text.format(f"{v:g}" if isinstance(v, float) else v)
                extra_md.append(said)
                extra_html.append(said)
    md = ("Paper case (the `paper_case` study): " + ", ".join(parts_md + extra_md) + ".")
    html = "Paper case: " + ", ".join(parts_html + extra_html) + "."
    is_t4 = window is not None and tuple(window) == TABLE4_WINDOW_S
    warning = None
    if window is not None and not is_t4:
        warning = (f"Window [{window[0]:g}, {window[1]:g}] s, not Table 4's "
                   f"[{TABLE4_WINDOW_S[0]:g}, {TABLE4_WINDOW_S[1]:g}] s: the ratios ours/paper "
                   "compare different windows.")
    return CaseLabels(window, is_t4, md, html, warning)
