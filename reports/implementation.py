"""The `implementation` study read back: its table and its verdicts (issue 23).

    rows = [{"metrics": ".../metrics.json", "law": "FxNTSMC", "set": "paper",
             "params": "paper", "axis": "delay_steps", "value": 1}, ...]
    df = implementation_frame(rows)        # one row per (run, axis): the centre run is on
                                           # every axis
    verdicts = implementation_verdicts(df) # per law and set and axis: robustness, chattering
    delay = delay_frame(rows)              # d = 1 against d = 0, every `fxsmc metrics` value

The frame's columns: law, param_set, params (the run's label), case ("FxNTSMC, paper"),
axis, value (h in s, d in steps, sigma_q in rad, N; NaN for "no encoder"), noise_dq (rad/s,
the noise axis' sigma_dq), status, reason, rmse_worst (rad: the largest joint RMSE over
Table 4's window), rmse_worst_joint, chattering (N m/s: the total variation of tau per
second over the window, summed over the joints, as the paper case's chattering verdict),
peak_tau (N m, the largest joint's), path (the metrics file).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from reports.claims import FAILS, HOLDS, PARTLY, UNKNOWN
from reports.numbers import fmt_number
from reports.tables import LAW_ORDER, joint_indices

STUDY = "implementation"
PROPOSED = "FxNTSMC"
BASELINES = ("NFTSMC1", "NFTSMC2")
# axis -> (title, x label, the effect it stands for); the x labels without values, true for
# any config (`axis_labels` adds the study's own)
AXES = {
    "step_s": ("controller period h", "controller period h (ms)", "sampling"),
    "delay_steps": ("measurement-to-torque delay d", "delay d (controller steps)", "delay"),
    "noise": ("sensor noise", "σ_q (rad)", "noise"),
    "encoder_counts": ("encoder", "encoder counts per revolution N (q in steps of 2π/N, "
                       "dq from its difference)", "encoder"),
}
# the scenario keys a study may set for every run of its own (cosim.sweep's
# STUDY_SCENARIO_KEYS, which this layer does not import; a test holds them equal)
STUDY_KEYS = ("step_s", "substep_s", "delay_steps", "noise_q", "noise_dq", "noise_seed",
              "encoder_counts")
# the metrics' window, as the rules and captions name it (reports.metrics: from 2 s to the
# end of the run, at most 20 s)
WINDOW_TEXT = "Table 4's window ([2, 20] s for 20 s runs)"
RMSE_BAND_RAD = 1e-3  # the settling band of the convergence verdict (|e| <= 1e-3 rad)
GROWTH_HOLDS, GROWTH_PARTLY = 2.0, 10.0

ROBUSTNESS_RULE = (
    "per law and set and axis, over the axis' values (the centre included): holds if every "
    f"run completes with its worst-joint RMSE over {WINDOW_TEXT} at most "
    f"{fmt_number(RMSE_BAND_RAD)} rad (the settling band of the convergence verdict); partly "
    "if every run completes but some exceed it; does not hold if a run diverges or fails; "
    "not tested without runs. Where the centre run alone (no effect) already gives the "
    "verdict, the evidence says so: then the effect does not decide it, and the ratio to "
    "the centre is what the effect does")
CHATTERING_RULE = (
    "FxNTSMC (each set): at every value of the axis, its chattering index (total variation "
    f"of τ per second over {WINDOW_TEXT}, summed over the joints) over the better baseline's at "
    "the same value (the baselines with the paper's gains; a diverged baseline counts as "
    "infinite): holds if below 0.1 at every value (the paper-case chattering rule, at each "
    "point), partly if below 1 at every value, does not hold otherwise or if an FxNTSMC run "
    "diverged. A baseline (the paper claims nothing of its chattering): its own index over "
    f"its centre value, holds if at most {GROWTH_HOLDS:g}× at every value, partly if at "
    f"most {GROWTH_PARTLY:g}×, does not hold beyond or if a run diverged. As for robustness, "
    "the evidence says when the centre alone already gives the verdict. On the h axis the "
    "index falls with h by construction (τ changes at most once per controller step, so a "
    "longer step means fewer changes per second): a lower index there is not less "
    "chattering per switch")


def case_label(law: str, pset: str) -> str:
    return f"{law}, {pset}"


def _worst(m: dict, key: str):
    vals = m.get(key)
    if not isinstance(vals, list) or any(v is None for v in vals):
        return None
    return max(vals)


def _row(spec: dict, m: dict) -> dict:
    n = len(joint_indices(m.keys()))
    rmse = [m.get(f"rmse_e{i + 1}") for i in range(n)]
    done = m.get("status") == "completed" and all(v is not None for v in rmse)
    chat = m.get("chattering")
    value = spec.get("value")
    noise_dq = math.nan
    if spec["axis"] == "noise" and isinstance(value, list | tuple):
        value, noise_dq = value
    return {
        "law": spec["law"], "param_set": spec["set"], "params": spec.get("params", spec["set"]),
        "case": case_label(spec["law"], spec["set"]), "axis": spec["axis"],
        "value": math.nan if value is None else float(value), "noise_dq": float(noise_dq),
        "status": m.get("status", "unknown"), "reason": m.get("reason", ""),
        "rmse_worst": max(rmse) if done else math.nan,
        "rmse_worst_joint": (1 + rmse.index(max(rmse))) if done else math.nan,
        "chattering": float(sum(chat)) if done and isinstance(chat, list) else math.nan,
        "peak_tau": _worst(m, "peak_tau") if done else math.nan,
        "path": str(spec["metrics"]),
    }


def implementation_frame(rows: list[dict]) -> pd.DataFrame:
    """One row per entry of `rows` (the study's runs with their axis and value; a run on
    several axes, the centre, once per axis), read from each run's metrics.json."""
    out = [_row(spec, json.loads(Path(spec["metrics"]).read_text(encoding="utf-8")))
           for spec in rows]
    df = pd.DataFrame(out, columns=list(_row({"law": "", "set": "", "axis": "",
                                               "metrics": ""}, {}).keys()))
    if df.empty:
        return df
    df["_l"] = df["law"].map(lambda law: LAW_ORDER.get(law, len(LAW_ORDER)))
    df["_a"] = df["axis"].map(lambda a: list(AXES).index(a) if a in AXES else len(AXES))
    # the encoder's "none" first (no quantisation), then N from fine to coarse
    df["_s"] = df["param_set"].map(lambda p: {"paper": 0, "equal-gain": 1}.get(p, 2))
    df["_v"] = [(-math.inf if math.isnan(v) else -v) if a == "encoder_counts" else v
                for a, v in zip(df["axis"], df["value"], strict=True)]
    df = df.sort_values(["_a", "_s", "_l", "param_set", "_v"], kind="stable")
    return df.drop(columns=["_l", "_a", "_s", "_v"]).reset_index(drop=True)


def cases(df: pd.DataFrame) -> list[tuple[str, str]]:
    """(law, set) pairs in the table's order."""
    return list(dict.fromkeys(zip(df["law"], df["param_set"], strict=True)))


@dataclass(frozen=True)
class EffectVerdict:
    law: str
    param_set: str
    axis: str
    robustness: str
    robustness_evidence: str
    chattering: str
    chattering_evidence: str


def _robustness(runs: pd.DataFrame) -> tuple[str, str]:
    if runs.empty:
        return UNKNOWN, "no runs"
    bad = runs[runs["status"] != "completed"]
    worst = runs["rmse_worst"].max()
    at = runs.loc[runs["rmse_worst"].idxmax(), "value"] if runs["rmse_worst"].notna().any() \
        else math.nan
    if not bad.empty:
        vals = ", ".join(_value_text(r["axis"], r["value"]) for _, r in bad.iterrows())
        return FAILS, f"{len(bad)} of {len(runs)} runs stopped ({vals})"
    ev = (f"all {len(runs)} runs complete; worst-joint RMSE up to {fmt_number(worst)} rad "
          f"(at {_value_text(runs.iloc[0]['axis'], at)})")
    centre = _centre_value(runs.iloc[0]["axis"], runs)
    if centre is not None and centre["rmse_worst"] > 0:
        ev += (f", {fmt_number(worst / centre['rmse_worst'])}× the centre's "
               f"{fmt_number(centre['rmse_worst'])} rad")
        if worst > RMSE_BAND_RAD and centre["rmse_worst"] > RMSE_BAND_RAD:
            ev += "; the centre alone is already above the band: the effect does not decide this"
    return (HOLDS if worst <= RMSE_BAND_RAD else PARTLY), ev


def centre_fields(config: dict | None) -> dict:
    """The study's centre from the config, as its runs get it (cosim.sweep: `defaults`, then
    the study's own STUDY_KEYS; its substep_s held on the h axis only): {step_s (s),
    substeps, held_substep_s (s or None), delay_steps, noise_q (rad), noise_dq (rad/s),
    noise_seed, encoder_counts (None: no encoder)}."""
    config = config or {}
    spec = (config.get("studies") or {}).get(STUDY) or {}
    d = {**(config.get("defaults") or {}), **{k: spec[k] for k in STUDY_KEYS if k in spec}}
    return {"step_s": float(d.get("step_s", 1e-3)), "substeps": int(d.get("substeps", 10)),
            "held_substep_s": spec.get("substep_s"), "delay_steps": int(d.get("delay_steps", 0)),
            "noise_q": float(d.get("noise_q", 0.0)), "noise_dq": float(d.get("noise_dq", 0.0)),
            "noise_seed": d.get("noise_seed", 0), "encoder_counts": d.get("encoder_counts")}


def centre_effects(c: dict) -> list[str]:
    """The effects on at the centre (`centre_fields`), as text: [] for the paper case."""
    out = []
    if c["delay_steps"]:
        out.append(f"d = {c['delay_steps']}")
    if c["noise_q"] or c["noise_dq"]:
        out.append(f"noise (σ_q, σ_dq) = ({_short(c['noise_q'])} rad, "
                   f"{_short(c['noise_dq'])} rad/s)")
    if c["encoder_counts"] is not None:
        out.append(f"an encoder of N = {c['encoder_counts']}")
    return out


def axis_labels(config: dict | None, df: pd.DataFrame | None = None) -> dict[str, str]:
    """axis -> the figure's x label with the study's own values: the h axis' held substep
    (or substep count), the delay's step h, the noise's σ_dq / σ_q when one ratio holds for
    every noisy run of `df` (the frame); AXES' labels without values for what neither
    gives."""
    labels = {a: AXES[a][1] for a in AXES}
    if config is not None:
        c = centre_fields(config)
        sub = c["held_substep_s"]
        labels["step_s"] += (f", plant substep {_short(1e3 * float(sub))} ms" if sub is not None
                             else f", {c['substeps']} plant substeps per step")
        labels["delay_steps"] = f"delay d (controller steps of {_short(1e3 * c['step_s'])} ms)"
    if df is not None and not df.empty:
        noisy = df[(df["axis"] == "noise") & (df["value"] > 0)]
        ratios = (noisy["noise_dq"] / noisy["value"]).to_numpy(dtype=float)
        if len(ratios) and all(math.isclose(r, ratios[0], rel_tol=1e-9) for r in ratios):
            labels["noise"] += f"; σ_dq = {_short(ratios[0])} σ_q (rad/s)"
        elif len(ratios):
            labels["noise"] += "; σ_dq (rad/s) per run in the table"
    return labels


def _short(v: float) -> str:
    """A configured value as written: 0.5, 2, 1e-5 (not the tables' 3-digit format)."""
    text = f"{v:.3g}"
    if "e" in text:
        mantissa, exp = text.split("e")
        text = f"{mantissa}e{int(exp)}"
    return text


def _value_text(axis: str, value) -> str:
    """An axis value as the table writes it: 'h = 0.5 ms', 'd = 1', 'σ_q = 1e-5 rad',
    'N = 2^12'."""
    v = float(value)
    if axis == "step_s":
        return f"h = {_short(1e3 * v)} ms"
    if axis == "delay_steps":
        return f"d = {int(v)}"
    if axis == "noise":
        return "no noise" if v == 0 else f"σ_q = {_short(v)} rad"
    if axis == "encoder_counts":
        return "no encoder" if math.isnan(v) else f"N = 2^{math.log2(v):g}"
    return f"{axis} = {fmt_number(v)}"


def _chattering_proposed(df_axis: pd.DataFrame, law: str, pset: str) -> tuple[str, str]:
    mine = df_axis[(df_axis["law"] == law) & (df_axis["param_set"] == pset)]
    base = df_axis[df_axis["law"].isin(BASELINES) & (df_axis["param_set"] == "paper")]
    if mine.empty or base.empty:
        return UNKNOWN, "no baseline runs on this axis" if not mine.empty else "no runs"
    ratios = []
    for _, r in mine.iterrows():
        b = base[base["value"].fillna(-1.0) == (-1.0 if math.isnan(r["value"]) else r["value"])]
        if r["status"] != "completed":
            return FAILS, f"FxNTSMC stopped at {_value_text(r['axis'], r['value'])}"
        best = min((c if s == "completed" else math.inf for c, s in
                    zip(b["chattering"], b["status"], strict=True)), default=math.nan)
        if math.isnan(best):
            continue
        ratios.append((r["chattering"] / best, r["value"]))
    if not ratios:
        return UNKNOWN, "no baseline run at the same values"
    worst, at = max(ratios, key=lambda p: p[0])
    axis = mine.iloc[0]["axis"]
    ev = (f"FxNTSMC / best baseline up to {fmt_number(worst)} (at "
          f"{_value_text(axis, at)}; {len(ratios)} values)")
    verdict = _ratio_verdict(worst)
    centre = _centre_value(axis, mine)
    if centre is not None:
        at_centre = [r for r, v in ratios if _same_value(axis, v, centre["value"])]
        if at_centre and verdict != HOLDS and _ratio_verdict(at_centre[0]) == verdict:
            ev += (f"; at the centre alone the ratio is already {fmt_number(at_centre[0])}: "
                   "the effect does not decide this")
    return verdict, ev


def _ratio_verdict(ratio: float) -> str:
    return HOLDS if ratio < 0.1 else PARTLY if ratio < 1.0 else FAILS


def _same_value(axis: str, a: float, b: float) -> bool:
    if axis == "encoder_counts":
        return (math.isnan(a) and math.isnan(b)) or a == b
    return abs(a - b) <= 1e-12 * max(1.0, abs(b))


def _centre_value(axis: str, runs: pd.DataFrame):
    """The row of the centre (d = 0, no noise, no encoder, h = 1 ms) among `runs`."""
    if axis == "step_s":
        hit = runs[(runs["value"] - 1e-3).abs() < 1e-12]
    elif axis == "encoder_counts":
        hit = runs[runs["value"].isna()]
    else:
        hit = runs[runs["value"] == 0]
    return None if hit.empty else hit.iloc[0]


def _chattering_growth(runs: pd.DataFrame) -> tuple[str, str]:
    if runs.empty:
        return UNKNOWN, "no runs"
    # a stopped run decides first (the rule: "does not hold ... if a run diverged"), the
    # centre's among them; only then is a missing centre "not tested"
    if (runs["status"] != "completed").any():
        r = runs[runs["status"] != "completed"].iloc[0]
        return FAILS, f"stopped at {_value_text(r['axis'], r['value'])}"
    centre = _centre_value(runs.iloc[0]["axis"], runs)
    if centre is None:
        return UNKNOWN, "the centre run is missing"
    growth = runs["chattering"] / float(centre["chattering"])
    i = growth.idxmax()
    ev = (f"chattering index up to {fmt_number(growth[i])}× its centre value "
          f"{fmt_number(centre['chattering'])} N m/s (at "
          f"{_value_text(runs.loc[i, 'axis'], runs.loc[i, 'value'])})")
    g = float(growth[i])
    return (HOLDS if g <= GROWTH_HOLDS else PARTLY if g <= GROWTH_PARTLY else FAILS), ev


def implementation_verdicts(df: pd.DataFrame) -> list[EffectVerdict]:
    """Per (law, set), FxNTSMC first, and axis: the robustness and chattering verdicts
    (ROBUSTNESS_RULE, CHATTERING_RULE), each with its evidence."""
    out = []
    if df.empty:
        return out
    # the proposed law first (the claims are its), then the baselines; effects in AXES order
    order = sorted(cases(df), key=lambda c: (c[0] != PROPOSED, LAW_ORDER.get(c[0], 99),
                                            c[1] != "paper", c[1]))
    for law, pset in order:
        for axis in [a for a in AXES if a in set(df["axis"])]:
            d = df[df["axis"] == axis]
            runs = d[(d["law"] == law) & (d["param_set"] == pset)]
            if runs.empty:
                continue
            rob, rob_ev = _robustness(runs)
            if law == PROPOSED:
                ch, ch_ev = _chattering_proposed(d, law, pset)
            else:
                ch, ch_ev = _chattering_growth(runs)
            out.append(EffectVerdict(law, pset, axis, rob, rob_ev, ch, ch_ev))
    return out


def implementation_markdown(df: pd.DataFrame, intro: dict | None = None) -> str:
    """The study's table (one block per axis) and its verdicts, for implementation.md;
    `intro`: reports.implementation_report.intro of the study's config (its centre and
    axes), else the centre is not described."""
    where = (f" ({intro['centre']}, {intro['step']}): " + "; ".join(intro["axes"])
             if intro else "")
    lines = ["# Beyond the paper: sampling, delay, noise and encoder", "",
             f"One effect at a time around the study's centre{where}. Worst-joint RMSE over "
             f"{WINDOW_TEXT} (rad), chattering index summed over the joints (N m/s).", ""]
    for axis, (title, _, _) in AXES.items():
        d = df[df["axis"] == axis] if not df.empty else df
        if d.empty:
            continue
        lines += [f"## {title}", "", "| law, set | value | status | worst-joint RMSE (rad) "
                  "| chattering (N m/s) |", "|---|---|---|---|---|"]
        for _, r in d.iterrows():
            lines.append(f"| {r['case']} | {_value_text(axis, r['value'])} | {r['status']} | "
                         f"{fmt_number(r['rmse_worst'])} | {fmt_number(r['chattering'])} |")
        lines.append("")
    verdicts = implementation_verdicts(df)
    if verdicts:
        lines += ["## Verdicts", "", "| law, set | effect | robustness | chattering |",
                  "|---|---|---|---|"]
        for v in verdicts:
            lines.append(f"| {case_label(v.law, v.param_set)} | {AXES[v.axis][2]} | "
                         f"{v.robustness}: {v.robustness_evidence} | {v.chattering}: "
                         f"{v.chattering_evidence} |")
        lines += ["", f"Robustness rule: {ROBUSTNESS_RULE}.", "",
                  f"Chattering rule: {CHATTERING_RULE}.", ""]
    return "\n".join(lines)
