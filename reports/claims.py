"""Verdicts on the claims of the paper's abstract, computed from the sweep's Table 4 frame.

Each verdict is "holds", "partly" or "does not hold", with the evidence (numbers from the
runs) and the figure that shows it. The rules are stated next to each claim; nothing here
is written with the result in mind: the same code gives the other verdict on other data.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import pandas as pd

from controllers.params import PAPER_LAWS  # the laws the claims compare (Table 4's)
from reports.tables import fmt_number, joint_indices

HOLDS, PARTLY, FAILS, UNKNOWN = "holds", "partly", "does not hold", "not tested"


@dataclass(frozen=True)
class Verdict:
    claim: str
    verdict: str
    evidence: str
    figure: str  # anchor of the figure in the report
    rule: str = ""  # how the verdict follows from the numbers, shown beside it


CONVERGENCE_RULE = (
    "holds if every FxNTSMC run of the initial-condition study and the paper case, with the "
    "paper's set, settles (|e| ≤ 1e-3 rad for good) within its own Eq. 23 bound + 2 s for "
    "the reaching phase; partly if that is true only with the equal-gain set; otherwise "
    "does not hold")
OBSERVER_RULE = (
    "observer RMSE over [2, 20] s / RMS of the true δ, worst joint, in the paper case: holds "
    "if below 5 % with the paper's gains and with equal gain (each set that was run); "
    "partly if below 5 % only with the paper's gains (the accuracy then depends on the "
    "controller's switching gain), or below 25 % with them; does not hold otherwise")
CHATTERING_RULE = (
    "holds if FxNTSMC's chattering (sum over joints) is below 10 % of the better baseline's "
    "with the paper's gains and at equal switching gain; partly if only with the paper's "
    "gains; otherwise does not hold")
FIXED_TIME_RULE = (
    "holds if every FxNTSMC run of the initial-condition study (paper's set) settles and the "
    "settling time grows by less than 15 % from the second-largest to the largest initial "
    "error; partly if that is true only with the equal-gain set; otherwise does not hold; "
    "not tested with fewer than three initial conditions")
ACCURACY_RULE = (
    "holds if FxNTSMC's joint RMSE (norm over joints) in the paper case is below both "
    "baselines' with the paper's gains; partly if only at equal switching gain; otherwise "
    "does not hold")


def _study(df, *studies):
    from reports.tables import in_study

    return pd.concat([in_study(df, s) for s in studies]).drop_duplicates(subset=["law",
                                                                               "params", "ic",
                                                                               "scale"])


def _row(df, law, pset="paper"):
    """The paper-case run of `law` with the named set `pset`."""
    case = _study(df, "paper_case")
    r = case[(case["law"] == law) & (case["param_set"] == pset)]
    return None if r.empty else r.iloc[0]


def _joint_norm(r) -> float:
    return float(math.sqrt(sum(float(r[f"rmse_e{i}"]) ** 2 for i in joint_indices(r.index))))


def _bound(r) -> float:
    """Eq. 23's bound of the run's own recorded gains (s)."""
    v = r.get("sliding_bound_s")
    return math.nan if v is None else float(v)


def _bounds_text(rows) -> str:
    vals = sorted({round(_bound(r), 6) for r in rows if math.isfinite(_bound(r))})
    if not vals:
        return "—"
    return " s, ".join(fmt_number(v) for v in vals) + " s"


def _settle(r) -> float | None:
    cols = [c for c in r.index if str(c).startswith("settle_s_")]
    vals = [r[c] for c in cols]
    if r["status"] != "completed" or any(v is None or (isinstance(v, float) and math.isnan(v))
                                         for v in vals):
        return None
    return float(max(vals))


def _sum(r, prefix) -> float:
    return float(sum(float(r[c]) for c in r.index if str(c).startswith(prefix)))


REFERENCE_LAW = "CTC"  # computed-torque control: the classical reference (not in the paper)


def _against_reference(df, value, what: str) -> str:
    """The same comparison against computed-torque control, per set run in the paper case;
    it does not change a verdict (the paper's claims are about its baselines), it says it.
    value: row -> float (lower is better)."""
    parts = []
    for pset in ("paper", "equal-gain"):
        fx, ref = _row(df, "FxNTSMC", pset), _row(df, REFERENCE_LAW, pset)
        if fx is None or ref is None or {fx["status"], ref["status"]} != {"completed"}:
            continue
        a, b = value(fx), value(ref)
        parts.append(f"{pset} sets: FxNTSMC {fmt_number(a)} vs CTC {fmt_number(b)} "
                     f"({'below' if a < b else 'not below'} it)")
    if not parts:
        return ""
    return (f" Against computed-torque control (not in the paper), {what}: "
            + "; ".join(parts) + ".")


def claim_convergence(df: pd.DataFrame) -> Verdict:
    """Rule: holds if every FxNTSMC run of the initial-condition study and the paper case,
    with the paper's set, settles (|e| <= 1e-3 rad) within one constant: its own Eq. 23
    bound (from the run's recorded gains) + 2 s for the reaching phase; partly if that is
    true only with the equal-gain set; otherwise does not hold; not tested without runs."""
    claim = ("The FxNTSM surface makes the control errors converge quickly, within a fixed "
             "time, without singularity.")
    out = {}
    used = []
    ic_runs = _study(df, "paper_case", "initial_condition", "initial_condition_equal_gain")
    for pset in ("paper", "equal-gain"):
        runs = ic_runs[(ic_runs["law"] == "FxNTSMC") & (ic_runs["param_set"] == pset)]
        rows = [r for _, r in runs.iterrows()]
        used += rows
        times = [_settle(r) for r in rows]
        late = sum(t is not None and not t <= _bound(r) + 2.0
                   for r, t in zip(rows, times, strict=True))
        out[pset] = (len(times), sum(t is None for t in times), late,
                     max((t for t in times if t is not None), default=None))
    fx = df[df["law"] == "FxNTSMC"]
    finite = bool((fx["status"] == "completed").all())

    def txt(pset):
        n, never, late, worst = out[pset]
        if n == 0:
            return f"{pset}: not run"
        if never == n:
            return (f"{pset}: the run does not settle" if n == 1 else
                    f"{pset}: none of the {n} runs settles")
        if n == 1:
            return f"{pset}: the one run settles after {fmt_number(worst)} s"
        settled = f"{n - never} of {n} runs settle" if never else f"all {n} runs settle"
        slow = f", the slowest after {fmt_number(worst)} s"
        return f"{pset}: {settled}{slow}" + (f" ({late} after the limit)" if late else "")

    # no FxNTSMC run: nothing to say about its singularity (an empty .all() is True)
    sing = ("no FxNTSMC run, singularity not tested" if fx.empty else
            "every FxNTSMC run stayed finite (no singularity)" if finite else
            "some FxNTSMC run stopped (see Failed runs)")
    ev = (f"{txt('paper')}; {txt('equal-gain')} (limit: each run's Eq. 23 bound, "
          f"{_bounds_text(used)}, + 2 s); {sing}.")
    ok = {p: out[p][0] > 0 and out[p][1] == 0 and out[p][2] == 0 for p in out}
    verdict = HOLDS if ok["paper"] else (PARTLY if ok["equal-gain"] else FAILS)
    if out["paper"][0] == 0:
        verdict = UNKNOWN
    return Verdict(claim, verdict, ev, "settle-vs-ic", CONVERGENCE_RULE)


def claim_observer(df: pd.DataFrame, delta_rms: dict[str, float]) -> Verdict:
    """Rule: OBSERVER_RULE. The paper's claim (Section 3.2, Figure 4) is that the FxDO
    estimates the lumped uncertainty accurately; Theorem 2 assumes |dδ/dt| < q̄. The
    equal-gain run is the same robot and reference with a larger switching gain: if the
    estimate is accurate only with the small one, the claim holds only in part."""
    claim = "The FxDO accurately approximates the lumped uncertainty within a fixed time."
    r = _row(df, "FxNTSMC")
    if r is None or r["status"] != "completed" or not delta_rms:
        return Verdict(claim, UNKNOWN, "the paper case of FxNTSMC was not run", "fig4",
                       OBSERVER_RULE)
    joints = joint_indices(r.index, "observer_rmse_")
    worst = max(float(r[f"observer_rmse_{i}"]) / delta_rms[f"paper/{i}"] for i in joints)
    r2 = _row(df, "FxNTSMC", "equal-gain")
    worst2 = None
    if r2 is not None and r2["status"] == "completed" and "equal-gain/1" in delta_rms:
        worst2 = max(float(r2[f"observer_rmse_{i}"]) / delta_rms[f"equal-gain/{i}"]
                     for i in joint_indices(r2.index, "observer_rmse_"))
    ev = (f"observer RMSE / RMS(δ) over [2, 20] s, worst joint: {fmt_number(100 * worst)} % "
          f"with the paper's gains (B = 0.1)")
    if worst2 is None:
        ev += "; equal gain not run"
    else:
        ev += f"; {fmt_number(100 * worst2)} % with equal gain (B = 13.1)"
        if worst2 >= 0.05:
            ev += (": the 13.1 rad/s² switching makes the true δ jump every step through "
                   "its 0.2·M·p̈ part, which no smooth estimate follows (Theorem 2 assumes "
                   "|dδ/dt| < q̄)")
    if worst < 0.05 and (worst2 is None or worst2 < 0.05):
        verdict = HOLDS
    elif worst < 0.25:
        verdict = PARTLY
    else:
        verdict = FAILS
    ev += (". Alone on a synthetic plant its settling time stays below 0.5 s for initial "
           "errors from 1e-2 to 1e3 (tests/test_controllers.py).")
    return Verdict(claim, verdict, ev, "fig4", OBSERVER_RULE)


def claim_chattering(df: pd.DataFrame) -> Verdict:
    """Rule: holds if FxNTSMC's chattering index (sum over joints) is below 10 % of both
    baselines' at the paper's gains AND at equal switching gain; partly if only at the
    paper's gains; does not hold otherwise."""
    claim = "The observer-based law significantly reduces chattering."
    vals = {}
    for pset in ("paper", "equal-gain"):
        rows = {law: _row(df, law, pset) for law in PAPER_LAWS}
        if any(v is None or v["status"] != "completed" for v in rows.values()):
            continue
        vals[pset] = {law: _sum(v, "chattering_") for law, v in rows.items()}
    if "paper" not in vals:
        return Verdict(claim, UNKNOWN, "the paper case was not run for all laws", "fig8",
                       CHATTERING_RULE)

    def ratio(p):
        v = vals[p]
        return v["FxNTSMC"] / min(v["NFTSMC1"], v["NFTSMC2"])

    ok_paper = ratio("paper") < 0.1
    ok_equal = "equal-gain" in vals and ratio("equal-gain") < 0.1
    ev = (f"total variation of τ per second after 2 s, FxNTSMC / best baseline: "
          f"{fmt_number(ratio('paper'))} with the paper's gains (B = 0.1 vs q̄ + B = 13.1)")
    if "equal-gain" in vals:
        ev += f", {fmt_number(ratio('equal-gain'))} at equal switching gain 13.1"
    verdict = HOLDS if ok_paper and ok_equal else (PARTLY if ok_paper else FAILS)
    if verdict == PARTLY:
        ev += ": the reduction comes with the smaller switching gain, not from the law itself"
    ev += "." + _against_reference(df, lambda r: _sum(r, "chattering_"), "chattering index")
    return Verdict(claim, verdict, ev, "fig8", CHATTERING_RULE)


def claim_fixed_time_bound(df: pd.DataFrame) -> Verdict:
    """Rule: holds if, for FxNTSMC with the paper's set, every run of the initial-condition
    study settles and the settling time saturates with the initial error (a fixed-time law's
    settling time is bounded; a finite-time law's grows without bound): from the
    second-largest to the largest ||e1(0)|| (read from each recording) it grows by less than
    15 %. Partly if that is true only with the equal-gain set; otherwise does not hold; not
    tested with fewer than three initial conditions."""
    claim = ("Global fixed-time stability: the convergence time is bounded independently of the "
             "initial condition and can be pre-computed from the design constants.")
    res = {}
    used = []
    ic_runs = _study(df, "paper_case", "initial_condition", "initial_condition_equal_gain")
    for pset in ("paper", "equal-gain"):
        rows = ic_runs[(ic_runs["law"] == "FxNTSMC") & (ic_runs["param_set"] == pset)
                       & ic_runs["initial_error_norm"].notna()]
        used += [r for _, r in rows.iterrows()]
        res[pset] = sorted(((float(r["initial_error_norm"]), _settle(r))
                            for _, r in rows.iterrows()), key=lambda p: p[0])
    if len(res["paper"]) < 3:
        return Verdict(claim, UNKNOWN, "the initial-condition study was not run", "settle-vs-ic",
                       FIXED_TIME_RULE)

    def ok(pts):
        if len(pts) < 3 or any(t is None for _, t in pts):
            return False
        (_, t_a), (_, t_b) = pts[-2], pts[-1]
        return t_b <= 1.15 * t_a

    def fmt(pts):
        return ", ".join(f"{fmt_number(e)} rad → "
                         f"{'never' if t is None else fmt_number(t) + ' s'}" for e, t in pts)

    ev = (f"settling time by ‖e1(0)‖, paper gains: {fmt(res['paper'])}; equal-gain: "
          f"{fmt(res['equal-gain']) or 'not run'}. The reaching-time bound of Eq. 35 depends on "
          f"Φ = Γ|e2|^(γ−1), which tends to 0 as e2 → 0 for γ = η/q > 1, so it is not a "
          f"constant of the design; only the sliding phase has one (Eq. 23: "
          f"{_bounds_text(used)}).")
    verdict = HOLDS if ok(res["paper"]) else (PARTLY if ok(res["equal-gain"]) else FAILS)
    return Verdict(claim, verdict, ev, "settle-vs-ic", FIXED_TIME_RULE)


def claim_accuracy(df: pd.DataFrame) -> Verdict:
    """Rule: holds if FxNTSMC's joint RMSE (norm over joints) in the paper case is below both
    baselines' with the paper's gains; partly if only at equal switching gain."""
    claim = ("The proposed controller gives the highest tracking accuracy of the three "
             "(Table 4).")
    out = {}
    for pset in ("paper", "equal-gain"):
        rows = {law: _row(df, law, pset) for law in PAPER_LAWS}
        if all(v is not None and v["status"] == "completed" for v in rows.values()):
            out[pset] = {law: _joint_norm(v) for law, v in rows.items()}
    if "paper" not in out:
        return Verdict(claim, UNKNOWN, "the paper case was not run for all laws", "fig7",
                       ACCURACY_RULE)

    def best(p):
        v = out[p]
        return v["FxNTSMC"] < min(v["NFTSMC1"], v["NFTSMC2"])

    def fmt(p):
        return ", ".join(f"{k} {fmt_number(v)}" for k, v in out[p].items())

    ev = f"‖RMSE(e1..en)‖ in rad, paper gains: {fmt('paper')}"
    if "equal-gain" in out:
        ev += f"; equal-gain: {fmt('equal-gain')}"
    ev += ". The paper reports about 1.6e-8 rad per joint for FxNTSMC."
    ev += _against_reference(df, _joint_norm, "‖RMSE(e1..en)‖ in rad")
    verdict = HOLDS if best("paper") else (
        PARTLY if "equal-gain" in out and best("equal-gain") else FAILS)
    return Verdict(claim, verdict, ev, "fig7", ACCURACY_RULE)


def all_verdicts(df: pd.DataFrame, delta_rms: dict[str, float]) -> list[Verdict]:
    """The five verdicts; df: the Table 4 frame (table4.csv), delta_rms: RMS of the true
    delta per '<set>/<joint>' (rad/s^2) from the paper-case recordings."""
    return [claim_convergence(df), claim_observer(df, delta_rms), claim_chattering(df),
            claim_fixed_time_bound(df), claim_accuracy(df)]


MC_MIN_SAMPLES = 10  # fewer robots say nothing about a rate of 95 %
ROBUSTNESS_RULE = (
    "holds if at least 95 % of FxNTSMC's sampled robots (paper gains) succeed and the "
    "bootstrap 95 % interval of its median worst-joint RMSE lies wholly below that of each "
    "other law run in the study with the same set, the baselines and computed-torque "
    "control (with no baseline run: at most partly); "
    "partly if at least 80 % succeed; does not hold below 80 %; not tested with fewer than "
    f"{MC_MIN_SAMPLES} FxNTSMC samples")


def claim_robustness(summary: pd.DataFrame | None) -> Verdict:
    """Rule (ROBUSTNESS_RULE), from the Monte Carlo study's summary
    (monte_carlo_summary.csv; success: completed, every joint settled to |e| <= 1e-3 rad
    for good, reports.monte_carlo.SUCCESS_RULE)."""
    claim = ("Robust anti-uncertainty ability: the proposed controller keeps tracking when "
             "the robot differs from its model (over many plausible robots, not one).")
    rows = (summary[summary["params"] == "paper"] if summary is not None and not summary.empty
            else None)
    fx = None if rows is None else rows[rows["law"] == "FxNTSMC"]
    if fx is None or fx.empty or int(fx.iloc[0]["n"]) < MC_MIN_SAMPLES:
        n = 0 if fx is None or fx.empty else int(fx.iloc[0]["n"])
        return Verdict(claim, UNKNOWN, f"the Monte Carlo study has {n} FxNTSMC sample(s) "
                       f"with the paper's set (at least {MC_MIN_SAMPLES} needed)", "monte-carlo",
                       ROBUSTNESS_RULE)
    f = fx.iloc[0]
    rate = float(f["success_rate"])

    def rmse(r):
        return (f"{r['law']} {fmt_number(r['rmse_joint_max_median'])} rad "
                f"[{fmt_number(r['rmse_joint_max_ci_lo'])}, "
                f"{fmt_number(r['rmse_joint_max_ci_hi'])}]")

    bases = [r for _, r in rows.iterrows() if r["law"] != "FxNTSMC"]
    below = [float(f["rmse_joint_max_ci_hi"]) < float(b["rmse_joint_max_ci_lo"]) for b in bases]
    ev = (f"FxNTSMC, paper gains: {int(f['n_success'])} of {int(f['n'])} sampled robots "
          f"succeed ({fmt_number(100 * rate)} %, Wilson 95 % interval "
          f"{fmt_number(100 * float(f['success_lo']))}–{fmt_number(100 * float(f['success_hi']))}"
          f" %); median worst-joint RMSE [bootstrap 95 % interval]: "
          + "; ".join(rmse(r) for r in [f, *bases]))
    if not bases:
        ev += " (no baseline in the study)"
    elif not all(below):
        ev += "; not below every baseline's interval"
    if rate >= 0.95 and bases and all(below):
        verdict = HOLDS
    elif rate >= 0.80:
        verdict = PARTLY
    else:
        verdict = FAILS
    return Verdict(claim, verdict, ev + ".", "monte-carlo", ROBUSTNESS_RULE)
