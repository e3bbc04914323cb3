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
    centre_effects,
    centre_fields,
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
                  "panels in its law's colour. Every other field is the centre's "
                  "({centre}, {step} {centre_effects}).")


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
    centre_effects: "without any effect", or the effects a study sets for all its runs,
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
    c = centre_fields(config)
    h0 = c["step_s"]
    on = centre_effects(c)
    sub = spec.get("substep_s")
    held = (f"the plant's substep held at {_short(1e3 * float(sub))} ms" if sub is not None
            else f"{c['substeps']} plant substeps per controller step")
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
            + f" rad, rad/s (seed {c['noise_seed']})"),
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
            "centre_effects": ("with " + ", ".join(on)) if on else "without any effect",
            "seed": c["noise_seed"],
            "axes": [clauses[a](axes[a]) for a in AXES if a in axes and a in clauses],
            "n_axes": len(axes), "example": example,
            "step_caption": step_caption[:1].upper() + step_caption[1:]}


def _caption(axis: str, intro: dict) -> str:
    common = COMMON_CAPTION
    for key in ("centre", "step", "centre_effects"):
        common = common.replace("{" + key + "}", intro[key])
    return CAPTIONS[axis].replace("{step_caption}", intro["step_caption"]).replace(
        "{seed}", str(intro["seed"])) + " " + common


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


# What the physics predicts for fmpy's Jacobi run against our d = 1 run on one plant
# (tests/test_effects_jacobi.py's docstring). A law without state: step for step the same
# run but for the torque over the first steps (the law evaluated on fmpy's zero inputs),
# which the sliding mode then carries; "as predicted" when every metric is within
# JACOBI_AGREES of d = 1, a tolerance of about twice the largest measured difference
# (JACOBI_MEASURED). A law with state (FxNTSMC's observer): no agreement predicted, fmpy
# reads its outputs after its step, with the state already advanced by it.
JACOBI_AGREES = 0.05
JACOBI_MEASURED = ("20 s on the reference plant, Table 4's window: NFTSMC1 1.4 %, NFTSMC2 "
                   "2.4 % (both e_z RMSE); 2 s, window [0.5, 2] s: NFTSMC1 2.7 %")
# the delay told apart from the schedule: the delay's effect on the metrics other than the
# observer's more than twice the Jacobi run's distance to the nearer of d = 0 and d = 1
DELAY_APART = 2.0
PLANT_NAMES = {"pybullet": "PyBullet", "reference": "reference (RK4)"}


def jacobi_rules() -> dict[str, str]:
    """The rules `_jacobi_summary` applies, as the report prints them beside its summaries:
    {stateless, stateful, delay}."""
    tol = f"{100 * JACOBI_AGREES:g} %"
    return {
        "stateless": "a law without state is predicted to give fmpy's Jacobi run step for "
        "step as our d = 1 run, but for the torque over the first steps (the law evaluated "
        f"on fmpy's zero inputs): identical but for the first step's torque; tolerance "
        f"{tol} on every metric, chosen from the measured values ({JACOBI_MEASURED})",
        "stateful": "a law with state (FxNTSMC's observer): no agreement predicted, because "
        "fmpy reads the law's outputs after its step, with its state already advanced by it",
        "delay": "for a law with state, when d = 1 moves the metrics other than the "
        "observer's RMSE from d = 0 by "
        f"no more than {DELAY_APART:g}× the Jacobi run's distance to the nearer of d = 0 and "
        f"d = 1 on those metrics (δ ≤ {DELAY_APART:g} min(Jacobi vs d = 1, Jacobi vs d = 0)),"
        " these runs do not tell the delay apart"}


def has_state(d: pd.DataFrame) -> bool:
    """Whether the case's law has a state, read from its metrics: an observer RMSE (the
    only state of the project's laws, FxNTSMC's observer; a stateless law has none)."""
    obs = d[d["metric"].str.startswith("observer_rmse")]
    return bool(obs[["d0", "d1"]].notna().any().any())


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


def _jacobi_summary(case: str, d: pd.DataFrame) -> str:
    """What the same-plant runs say, by the rules of `jacobi_rules`: Jacobi against d = 1
    and d = 0, the prediction for the law (with or without state) and, for a law with state,
    whether these runs tell the delay apart."""
    k1, v1 = _worst(d, "jacobi_vs_d1")
    k0, v0 = _worst(d, "jacobi_vs_d0")
    kd, vd = _worst(d, "rel_diff")
    tol = f"{100 * JACOBI_AGREES:g} %"
    text = (f"{case}, reference plant: d = 1 moves the metrics from d = 0 by up to {_pct(vd)} "
            f"({kd}); the Jacobi run is within {_pct(v1)} of d = 1 (worst {k1}) and "
            f"{_pct(v0)} of d = 0 (worst {k0})")
    nearer = "d = 0" if v0 < v1 else "d = 1"
    if not has_state(d):
        if v1 <= JACOBI_AGREES:
            return (f"{text}: as predicted for a law without state, identical to d = 1 but "
                    f"for the first step's torque (within {tol}).")
        return (f"{text}: not the agreement within {tol} predicted for a law without state; "
                f"the Jacobi run is nearer {nearer}.")
    text += (": for a law with state no agreement is predicted (fmpy reads its outputs after "
             f"its step); the Jacobi run is nearer {nearer}.")
    kt, vt = _worst(d, "jacobi_vs_d1", exclude="observer_rmse")
    kt0, vt0 = _worst(d, "jacobi_vs_d0", exclude="observer_rmse")
    ktd, vtd = _worst(d, "rel_diff", exclude="observer_rmse")
    if (kt, kt0) != (k1, k0):  # the observer's RMSE is the worst of one: shown apart
        obs = d[d["metric"] == (k1 if k1.startswith("observer_rmse") else k0)].iloc[0]
        text += (f" The observer's RMSE ({obs['metric']}): Jacobi {fmt_number(obs['jacobi'])}, "
                 f"d = 0 {fmt_number(obs['d0'])}, d = 1 {fmt_number(obs['d1'])}; the other "
                 f"metrics are within {_pct(vt)} of d = 1 (worst {kt}) and {_pct(vt0)} of "
                 f"d = 0 (worst {kt0}), the nearer {'d = 0' if vt0 < vt else 'd = 1'}.")
    text += (f" d = 1 moves the metrics other than the observer's RMSE by up to {_pct(vtd)} "
             f"({ktd})")
    if vtd <= DELAY_APART * min(vt, vt0):
        return f"{text}: these runs do not tell the delay apart."
    return f"{text}: more than {DELAY_APART:g}× the nearer distance, the delay told apart."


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
    verdicts, robustness_rule, chattering_rule, delay (rows), delay_summaries, jacobi_rules
    (the rules of the summaries), system_present (a Jacobi run beside the study's),
    table_name, intro (`intro`)}."""
    out = {"configured": implementation_configured(config), "present": False, "tables": [],
           "figures": [], "verdicts": [], "robustness_rule": ROBUSTNESS_RULE,
           "chattering_rule": CHATTERING_RULE, "delay": [], "delay_summaries": [],
           "system_present": False, "table_name": TABLE_NAME, "intro": intro(config),
           "jacobi_rules": jacobi_rules()}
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
                                   "caption": _caption(axis, out["intro"]),
                                   "src": src})
    delay_path = Path(table_csv).with_name(DELAY_NAME)
    delay = pd.read_csv(delay_path) if delay_path.is_file() else None
    out["delay"], out["delay_summaries"] = delay_explanation(delay)
    out["system_present"] = bool(out["delay_summaries"])
    return out
