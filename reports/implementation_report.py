"""The report's section "Beyond the paper: sampling, delay, noise and encoder", read from the
files the implementation rule wrote beside Table 4 (`<tables>/implementation.csv`,
`implementation_delay.csv`: d = 1 against d = 0 per plant, and on the reference plant the
`fmi_system` study's Jacobi run beside both, when that study runs) and the figures
`<figures>/implementation_<axis>.png`; its introduction from the study's config (its laws,
sets and axis values).

    section = implementation_section(config, table_csv, figures_dir)

The section is shown only when the configuration has the study; configured but without its
table, it says so.
"""

from __future__ import annotations

import base64
import math
from pathlib import Path

import pandas as pd

from reports.implementation import (
    AXES,
    CHATTERING_RULE,
    ROBUSTNESS_RULE,
    STUDY,
    _short,
    _value_text,
    case_label,
    implementation_verdicts,
)
from reports.numbers import fmt_column, fmt_number

TABLE_NAME = "implementation.csv"
DELAY_NAME = "implementation_delay.csv"
CAPTIONS = {
    "step_s": "{step_caption}; log axes where the values span decades.",
    "delay_steps": "A measurement-to-torque delay of d controller steps (the torque applied "
    "over [t_k, t_k+1] is the one computed from the measurement of t_{k−d}; 0 before the "
    "first one reaches the plant).",
    "noise": "White Gaussian noise on the measured q and dq, at the (σ_q, σ_dq) pairs of "
    "the introduction against σ_q, the same sequence (seed {seed}) for every law; \"0\" is "
    "the noise-free centre, drawn one decade left of the smallest σ behind the break mark.",
    "encoder_counts": "An encoder of N counts per revolution (q quantised to 2π/N, dq the "
    "backward difference of the quantised q over h, no dq sensor); \"none\" is the exact "
    "measurement of the centre, the encoder coarsening to the right.",
}
COMMON_CAPTION = ("Left: the worst joint's RMSE over Table 4's window ([2, 20] s for 20 s "
                  "runs); right: the chattering index (total variation of τ per second over "
                  "the same window, summed over the "
                  "joints). A line per law and set (FxNTSMC's equal-gain set dotted, open "
                  "markers); a run that did not complete is a cross at the top of both "
                  "panels in its law's colour. Every other field is the paper case's.")


def _set_of(values: list[str]) -> str:
    return "{" + ", ".join(values) + "}"


def _sci(v: float) -> str:
    """A noise level as the config's decades read: 1e-5, 2.5e-3 (0 as 0)."""
    if v == 0:
        return "0"
    mantissa, exp = f"{v:.3e}".split("e")
    return f"{mantissa.rstrip('0').rstrip('.')}e{int(exp)}"


def _counts_text(n) -> str:
    if n is None:
        return "none"
    n = int(n)
    return f"2^{n.bit_length() - 1}" if n > 1 and n & (n - 1) == 0 else str(n)


def intro(config: dict, df: pd.DataFrame | None = None) -> dict:
    """The section's introduction from the study's config (not fixed text: a config with
    other values reads true): {centre: "s = 0.2, the paper's p(0), 20 s", cases:
    "FxNTSMC (paper, equal-gain), NFTSMC1 (paper) and NFTSMC2 (paper)", axes: [one clause
    per configured axis, in AXES order], step: "h = 1 ms" (the centre's period),
    step_caption: the h axis' caption, example: a run's folder under results/runs/ (from
    `df`'s paths)}."""
    spec = (config.get("studies") or {}).get(STUDY) or {}
    defaults = config.get("defaults") or {}
    axes = spec.get("axes") or {}
    by_law = spec.get("params_by_law") or {}
    laws = list(spec.get("laws") or []) + [law for law in by_law if law not in
                                           (spec.get("laws") or [])]
    cases = [f"{law} ({', '.join(by_law.get(law) or spec.get('params') or [])})"
             for law in laws]
    cases_text = (", ".join(cases[:-1]) + " and " + cases[-1]) if len(cases) > 1 else \
        "".join(cases)
    scales = [_short(float(x)) for x in spec.get("scales") or []]
    ics = ["the paper's p(0) = (−1.6, −1, −0.5) rad" if ic == "paper" else
           f"initial condition {ic}" for ic in spec.get("ics") or []]
    centre = ", ".join(
        ([f"s = {scales[0]}" if len(scales) == 1 else f"s ∈ {_set_of(scales)}"]
         if scales else []) + ics
        + ([f"{_short(float(defaults['duration_s']))} s"] if "duration_s" in defaults else []))
    h0 = float(defaults.get("step_s", 1e-3))
    sub = spec.get("substep_s")
    held = (f"the plant's substep held at {_short(1e3 * float(sub))} ms" if sub is not None
            else f"{int(defaults.get('substeps', 10))} plant substeps per controller step")
    clauses = {
        "step_s": lambda v: (f"the controller period h ∈ "
                             f"{_set_of([_short(1e3 * float(h)) for h in v])} ms with {held}"),
        "delay_steps": lambda v: (f"a delay of d ∈ {_set_of([str(int(d)) for d in v])} "
                                  "controller steps between the measurement and the torque "
                                  "it gives"),
        "noise": lambda v: (
            "white Gaussian noise on the measured q and dq, (σ_q, σ_dq) ∈ "
            + _set_of(["0" if not (float(a) or float(b)) else
                       f"({_sci(float(a))}, {_sci(float(b))})" for a, b in v])
            + f" rad, rad/s (seed {spec.get('noise_seed', defaults.get('noise_seed', 0))})"),
        "encoder_counts": lambda v: (
            f"an encoder of N ∈ {_set_of([_counts_text(n) for n in v])} counts per "
            "revolution (q quantised to 2π/N rad, dq the backward difference of the "
            "quantised q over h)"),
    }
    example = ""
    if df is not None and not df.empty:
        moved = df[df["params"] != df["param_set"]]
        path = Path(str((moved if not moved.empty else df).iloc[0]["path"])).parent
        parts = path.parts
        example = "/".join(parts[parts.index("runs") + 1:]) + "/" if "runs" in parts else ""
    step_caption = (clauses["step_s"](axes["step_s"]) if "step_s" in axes else "")
    return {"centre": centre, "cases": cases_text, "step": f"h = {_short(1e3 * h0)} ms",
            "seed": spec.get("noise_seed", defaults.get("noise_seed", 0)),
            "axes": [clauses[a](axes[a]) for a in AXES if a in axes and a in clauses],
            "n_axes": len(axes), "example": example,
            "step_caption": step_caption[:1].upper() + step_caption[1:]}


def _caption(axis: str, intro: dict) -> str:
    return CAPTIONS[axis].replace("{step_caption}", intro["step_caption"]).replace(
        "{seed}", str(intro["seed"]))


def implementation_configured(config: dict) -> bool:
    studies = config.get("studies") or {}
    return isinstance(studies, dict) and bool(studies.get(STUDY))


def _img(path: Path) -> str | None:
    if not path.is_file():
        return None
    return "data:image/png;base64," + base64.b64encode(path.read_bytes()).decode("ascii")


def _table(df: pd.DataFrame) -> list[dict]:
    """One block per axis: {axis, title, rows: [{case, value, status, rmse, chattering,
    cls}]}, one number format per column over the whole study."""
    rmse = iter(fmt_column(list(df["rmse_worst"])))
    chat = iter(fmt_column(list(df["chattering"])))
    blocks: dict[str, dict] = {}
    for _, r in df.iterrows():
        b = blocks.setdefault(r["axis"], {"axis": r["axis"], "title": AXES.get(
            r["axis"], (r["axis"],))[0], "rows": []})
        done = r["status"] == "completed"
        b["rows"].append({"case": r["case"], "value": _value_text(r["axis"], r["value"]),
                          "status": r["status"] if done else f"{r['status']}: {r['reason']}",
                          "rmse": next(rmse), "chattering": next(chat),
                          "cls": "" if done else "bad"})
    return [blocks[a] for a in AXES if a in blocks] + [
        b for a, b in blocks.items() if a not in AXES]


def _pct(v) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "—"
    return "∞" if math.isinf(float(v)) else f"{fmt_number(100 * float(v))} %"


# Jacobi against our d = 1 run on one plant: "closely" means every metric within this
# (tests/test_effects_jacobi.py holds 4 % over 2 s for NFTSMC1)
JACOBI_AGREES = 0.05
PLANT_NAMES = {"pybullet": "PyBullet", "reference": "reference (RK4)"}


def _worst(d: pd.DataFrame, col: str, exclude: str | None = None) -> tuple[str, float]:
    """(metric, value) of the largest `col` among the rows (metrics starting with `exclude`
    left out); ("", nan) when none."""
    if exclude:
        d = d[~d["metric"].str.startswith(exclude)]
    vals = d[col].astype(float)
    if vals.notna().sum() == 0:
        return "", math.nan
    i = vals.idxmax()
    return str(d.loc[i, "metric"]), float(vals[i])


_SCHEDULE = ("the law's first step on fmpy's zero inputs, and its outputs read after its "
             "step, with its state already advanced by it")


def _jacobi_summary(case: str, d: pd.DataFrame) -> str:
    """What the same-plant runs say: Jacobi against d = 1 (expected to agree closely, within
    JACOBI_AGREES: a one-step delay is what the Jacobi master does) and against d = 0, and
    where they do not agree, what differs (the observer, read after the law's step; the
    schedule)."""
    k1, v1 = _worst(d, "jacobi_vs_d1")
    k0, v0 = _worst(d, "jacobi_vs_d0")
    kd, vd = _worst(d, "rel_diff")
    text = (f"{case}, reference plant: d = 1 moves the metrics from d = 0 by up to {_pct(vd)} "
            f"({kd}); the Jacobi run is within {_pct(v1)} of d = 1 (worst {k1}) and "
            f"{_pct(v0)} of d = 0 (worst {k0})")
    if v1 <= JACOBI_AGREES:
        return f"{text}: they agree closely, as a one-step delay predicts."
    text += (f": not the close agreement (within {100 * JACOBI_AGREES:g} %) a one-step delay "
             "alone predicts.")
    if v0 < v1:
        text = f"{text[:-1]}; the Jacobi run is nearer d = 0 than d = 1."
    if not k1.startswith("observer_rmse"):
        return f"{text} What differs besides the delay is the schedule: {_SCHEDULE}."
    obs = d[d["metric"] == k1].iloc[0]
    kt, vt = _worst(d, "jacobi_vs_d1", exclude="observer_rmse")
    kt0, vt0 = _worst(d, "jacobi_vs_d0", exclude="observer_rmse")
    ktd, vtd = _worst(d, "rel_diff", exclude="observer_rmse")
    text += (f" The observer's RMSE differs ({k1}: Jacobi {fmt_number(obs['jacobi'])}, "
             f"d = 0 {fmt_number(obs['d0'])}, d = 1 {fmt_number(obs['d1'])}): fmpy reads the "
             "law's outputs after its step, with the observer's state already advanced by "
             "it, where our loop reads them before (the schedule of the law's state, not the "
             "delay).")
    if vt <= JACOBI_AGREES:
        return (f"{text} Every other metric agrees with d = 1 (within {_pct(vt)}, worst {kt}; "
                f"d = 0: {_pct(vt0)}, worst {kt0}).")
    text += (f" The other metrics are within {_pct(vt)} of d = 1 (worst {kt}) and "
             f"{_pct(vt0)} of d = 0 (worst {kt0}), and the delay itself moves them by up to "
             f"{_pct(vtd)} ({ktd})")
    if vtd <= 2 * max(vt, vt0):
        return (f"{text}: here the schedule's other differences ({_SCHEDULE}) are as large "
                "as the delay's effect, so these runs do not tell the delay apart.")
    return f"{text}."


def delay_explanation(delay: pd.DataFrame | None) -> tuple[list[dict], list[str]]:
    """(rows, summaries) from implementation_delay.csv. A row per law, set and plant, every
    number in it from runs on that one plant: d = 1 against d = 0 (its largest relative
    difference over every `fxsmc metrics` value, per joint, and the metric), and on the
    reference plant the Jacobi run against d = 0 and against d = 1, with the metric each
    is largest on ("—" where that plant has no Jacobi run). A summary per case with a
    Jacobi run (`_jacobi_summary`)."""
    if delay is None or delay.empty:
        return [], []
    if "plant" not in delay:  # a table of before the plants were named: the study's plant
        delay = delay.assign(plant="pybullet")
    rows, summaries = [], []
    for (law, pset, plant), d in delay.groupby(["law", "params", "plant"], sort=False):
        case = case_label(law, pset)
        k, v = _worst(d, "rel_diff")
        row = {"case": case, "plant": PLANT_NAMES.get(plant, plant), "d1_key": k,
               "d1": _pct(v), "jacobi_d0_key": "", "jacobi_d0": "—", "jacobi_d1_key": "",
               "jacobi_d1": "—"}
        if "jacobi" in d and d["jacobi_vs_d0"].notna().any():
            k0, v0 = _worst(d, "jacobi_vs_d0")
            k1, v1 = _worst(d, "jacobi_vs_d1")
            row.update(jacobi_d0_key=k0, jacobi_d0=_pct(v0), jacobi_d1_key=k1,
                       jacobi_d1=_pct(v1))
            summaries.append(_jacobi_summary(case, d))
        rows.append(row)
    # a law and set's rows together, the plant with the Jacobi run first
    cases = list(dict.fromkeys(r["case"] for r in rows))
    rows.sort(key=lambda r: (cases.index(r["case"]), r["jacobi_d1"] == "—"))
    return rows, summaries


def implementation_section(config: dict, table_csv: str | Path, figures_dir: str | Path
                           ) -> dict:
    """The template's `implementation` entry: {configured, present, tables, figures,
    verdicts, robustness_rule, chattering_rule, delay (rows), delay_summaries, system_present
    (a Jacobi run beside the study's), table_name, intro (`intro`)}."""
    out = {"configured": implementation_configured(config), "present": False, "tables": [],
           "figures": [], "verdicts": [], "robustness_rule": ROBUSTNESS_RULE,
           "chattering_rule": CHATTERING_RULE, "delay": [], "delay_summaries": [],
           "system_present": False, "table_name": TABLE_NAME, "intro": intro(config),
           "jacobi_agrees": f"{100 * JACOBI_AGREES:g} %"}
    if not out["configured"]:
        return out
    path = Path(table_csv).with_name(TABLE_NAME)
    if not path.is_file():
        return out
    df = pd.read_csv(path)
    if df.empty:
        return out
    out["present"] = True
    out["intro"] = intro(config, df)
    out["tables"] = _table(df)
    for v in implementation_verdicts(df):
        out["verdicts"].append({"case": case_label(v.law, v.param_set),
                                "effect": AXES[v.axis][2], "robustness": v.robustness,
                                "robustness_evidence": v.robustness_evidence,
                                "chattering": v.chattering,
                                "chattering_evidence": v.chattering_evidence})
    for axis in AXES:
        src = _img(Path(figures_dir) / f"implementation_{axis}.png")
        if src is not None:
            out["figures"].append({"id": f"impl-{axis.replace('_', '-')}",
                                   "title": f"Beyond the paper: {AXES[axis][0]}",
                                   "caption": f"{_caption(axis, out['intro'])} "
                                              f"{COMMON_CAPTION}",
                                   "src": src})
    delay_path = Path(table_csv).with_name(DELAY_NAME)
    delay = pd.read_csv(delay_path) if delay_path.is_file() else None
    out["delay"], out["delay_summaries"] = delay_explanation(delay)
    out["system_present"] = bool(out["delay_summaries"])
    return out
