"""Every verdict rule of reports/claims.py on small synthetic Table 4 frames.

Each rule is run on frames built to give each of its outcomes (holds / partly / does not
hold / not tested): the same code must give the other verdict on other data. The frames
have the columns table4.csv has (reports/tables.py), with made-up numbers.
"""

from __future__ import annotations

import math

import pandas as pd
import pytest

from reports import claims as C

N = 3  # joints of the synthetic runs (one test below uses 2)


def run(law, pset="paper", ic="paper", studies="paper_case", *, n=N, status="completed",
        settle=1.0, rmse=1e-3, chattering=10.0, observer=0.01, bound=1.87, e0=1.76):
    """One table4.csv row; scalars are repeated over the n joints."""
    row = {"law": law, "params": pset, "param_set": pset, "ic": ic, "scale": 0.2,
           "status": status, "reason": "" if status == "completed" else "blew up",
           "studies": studies, "rmse_ex": rmse, "rmse_ey": rmse, "rmse_ez": rmse,
           "sliding_bound_s": bound if law == "FxNTSMC" else math.nan,
           "initial_error_norm": e0}
    for i in range(1, n + 1):
        row[f"rmse_e{i}"] = rmse
        row[f"settle_s_{i}"] = settle
        row[f"chattering_{i}"] = chattering
        row[f"observer_rmse_{i}"] = observer if law == "FxNTSMC" else math.nan
    return row


def frame(*rows) -> pd.DataFrame:
    return pd.DataFrame(list(rows))


def paper_case(fx_paper=None, fx_equal=None, base=None):
    """The six paper-case runs; keyword dicts override the runs' fields."""
    base = base or {}
    return [run("FxNTSMC", "paper", **(fx_paper or {})),
            run("FxNTSMC", "equal-gain", **(fx_equal or {})),
            *(run(law, p, **base) for law in ("NFTSMC1", "NFTSMC2")
              for p in ("paper", "equal-gain"))]


def ic_study(pset, settles, e0s=(0.5, 1.0, 2.0, 4.0), bound=1.87):
    study = "initial_condition" if pset == "paper" else "initial_condition_equal_gain"
    return [run("FxNTSMC", pset, ic=f"err{e}", studies=study, settle=t, e0=e, bound=bound)
            for e, t in zip(e0s, settles, strict=True)]


# --- convergence: settle within each run's own Eq. 23 bound + 2 s -------------------------

@pytest.mark.parametrize("paper_t, equal_t, verdict", [
    (3.0, 3.0, C.HOLDS),            # 3.0 <= 1.87 + 2
    (4.5, 3.0, C.PARTLY),           # paper set too slow, equal-gain in time
    (math.nan, 3.0, C.PARTLY),      # paper set never settles
    (4.5, 4.5, C.FAILS),
    (math.nan, math.nan, C.FAILS),
])
def test_convergence_rule(paper_t, equal_t, verdict):
    df = frame(*paper_case({"settle": paper_t}, {"settle": equal_t}),
               *ic_study("paper", [paper_t] * 4), *ic_study("equal-gain", [equal_t] * 4))
    v = C.claim_convergence(df)
    assert v.verdict == verdict, v.evidence


def test_convergence_uses_each_runs_recorded_bound():
    """The same settling times pass with the paper's bound (1.87 s) and fail when the
    run's gains give a smaller one: the bound comes from the row, not from a fixed set."""
    ok = frame(*paper_case({"settle": 3.5}), *ic_study("paper", [3.5] * 4))
    assert C.claim_convergence(ok).verdict == C.HOLDS
    tight = frame(*paper_case({"settle": 3.5, "bound": 1.0}),
                  *ic_study("paper", [3.5] * 4, bound=1.0))
    v = C.claim_convergence(tight)
    # the paper set now fails; the equal-gain run (1.0 s, bound 1.87 s) keeps it partly
    assert v.verdict == C.PARTLY and "1.00 s, 1.87 s" in v.evidence


def test_convergence_not_tested_without_runs():
    df = frame(*[r for r in paper_case() if r["law"] != "FxNTSMC"])
    assert C.claim_convergence(df).verdict == C.UNKNOWN


def test_convergence_evidence_reads_as_a_sentence():
    df = frame(*paper_case({"settle": math.nan}), *ic_study("paper", [math.nan] * 4))
    ev = C.claim_convergence(df).evidence
    assert "none of the 5 runs settles" in ev and "—" not in ev and "0/" not in ev
    df = frame(*paper_case(), *ic_study("paper", [1.0, 2.0, 2.5, math.nan]))
    assert "4 of 5 runs settle, the slowest after 2.50 s" in C.claim_convergence(df).evidence


# --- observer: RMSE(delta_hat - delta) / RMS(delta) ---------------------------------------

DELTA = {f"{p}/{i}": 1.0 for p in ("paper", "equal-gain") for i in range(1, N + 1)}


@pytest.mark.parametrize("obs, verdict", [(0.04, C.HOLDS), (0.2, C.PARTLY), (0.3, C.FAILS)])
def test_observer_rule(obs, verdict):
    v = C.claim_observer(frame(*paper_case({"observer": obs})), DELTA)
    assert v.verdict == verdict, v.evidence


def test_observer_rule_takes_the_worst_joint():
    row = run("FxNTSMC")
    row["observer_rmse_2"] = 0.3
    assert C.claim_observer(frame(row), DELTA).verdict == C.FAILS


def test_observer_accurate_only_with_the_small_switching_gain_is_partly():
    """The equal-gain run's estimate is off by 45 % while the paper's gains give 1 %: the
    accuracy depends on the controller's gain, so the claim holds only in part, and the
    evidence says both numbers and why."""
    v = C.claim_observer(frame(*paper_case({"observer": 0.01}, {"observer": 0.45})), DELTA)
    assert v.verdict == C.PARTLY
    assert "1.00 % with the paper's gains" in v.evidence and "45.0 % with equal gain" in v.evidence
    assert "Theorem 2" in v.evidence and v.rule == C.OBSERVER_RULE
    alone = frame(*[r for r in paper_case() if r["param_set"] == "paper"])
    v = C.claim_observer(alone, DELTA)
    assert v.verdict == C.HOLDS and "equal gain not run" in v.evidence


def test_every_verdict_carries_its_rule():
    df = frame(*paper_case(), *ic_study("paper", [1.0] * 4))
    verdicts = C.all_verdicts(df, DELTA)
    assert [v.rule for v in verdicts] == [C.CONVERGENCE_RULE, C.OBSERVER_RULE,
                                          C.CHATTERING_RULE, C.FIXED_TIME_RULE,
                                          C.ACCURACY_RULE]
    assert all(len(v.rule) > 40 for v in verdicts)


def test_observer_not_tested():
    assert C.claim_observer(frame(*paper_case()), {}).verdict == C.UNKNOWN
    diverged = frame(*paper_case({"status": "diverged"}))
    assert C.claim_observer(diverged, DELTA).verdict == C.UNKNOWN


# --- chattering: FxNTSMC / best baseline < 10 % at both sets ------------------------------

@pytest.mark.parametrize("paper_c, equal_c, verdict", [
    (0.5, 0.5, C.HOLDS), (0.5, 5.0, C.PARTLY), (5.0, 5.0, C.FAILS), (5.0, 0.5, C.FAILS)])
def test_chattering_rule(paper_c, equal_c, verdict):
    df = frame(*paper_case({"chattering": paper_c}, {"chattering": equal_c}))
    v = C.claim_chattering(df)
    assert v.verdict == verdict, v.evidence
    if verdict == C.PARTLY:
        assert "smaller switching gain" in v.evidence


def test_chattering_not_tested_when_a_law_is_missing():
    df = frame(*[r for r in paper_case() if r["law"] != "NFTSMC2"])
    assert C.claim_chattering(df).verdict == C.UNKNOWN


# --- fixed time: the settling time saturates with ||e1(0)|| -------------------------------

@pytest.mark.parametrize("paper_ts, equal_ts, verdict", [
    ([1.0, 2.0, 2.5, 2.6], [1.0, 1.5, 1.6, 1.6], C.HOLDS),      # +4 % at the largest error
    ([1.0, 2.0, 3.0, 4.0], [1.0, 1.5, 1.6, 1.6], C.PARTLY),     # +33 %: grows with e1(0)
    ([1.0, 2.0, 2.5, math.nan], [1.0, 1.5, 1.6, 1.6], C.PARTLY),
    ([1.0, 2.0, 3.0, 4.0], [1.0, 2.0, 3.0, 4.0], C.FAILS),
])
def test_fixed_time_rule(paper_ts, equal_ts, verdict):
    df = frame(*ic_study("paper", paper_ts), *ic_study("equal-gain", equal_ts))
    v = C.claim_fixed_time_bound(df)
    assert v.verdict == verdict, v.evidence


def test_fixed_time_orders_by_the_recorded_initial_error():
    """Rows listed out of order: the rule sorts by initial_error_norm, not by row or name."""
    rows = ic_study("paper", [2.6, 1.0, 2.5, 2.0], e0s=(4.0, 0.5, 2.0, 1.0))
    assert C.claim_fixed_time_bound(frame(*rows)).verdict == C.HOLDS
    rows = ic_study("paper", [2.0, 1.0, 2.5, 2.6], e0s=(4.0, 0.5, 2.0, 1.0))  # 2.6 -> 2.0
    assert C.claim_fixed_time_bound(frame(*rows)).verdict == C.HOLDS
    rows = ic_study("paper", [4.0, 1.0, 3.0, 2.0], e0s=(4.0, 0.5, 2.0, 1.0))
    assert C.claim_fixed_time_bound(frame(*rows)).verdict == C.FAILS


def test_fixed_time_not_tested_with_two_initial_conditions():
    df = frame(*ic_study("paper", [1.0, 2.0], e0s=(0.5, 1.0)))
    assert C.claim_fixed_time_bound(df).verdict == C.UNKNOWN


# --- accuracy: FxNTSMC's joint RMSE below both baselines' ---------------------------------

@pytest.mark.parametrize("paper_r, equal_r, verdict", [
    (1e-4, 1e-4, C.HOLDS), (1e-2, 1e-4, C.PARTLY), (1e-2, 1e-2, C.FAILS)])
def test_accuracy_rule(paper_r, equal_r, verdict):
    df = frame(*paper_case({"rmse": paper_r}, {"rmse": equal_r}))
    v = C.claim_accuracy(df)
    assert v.verdict == verdict, v.evidence


def test_accuracy_not_tested_when_a_run_diverged():
    df = frame(*paper_case(base={"status": "diverged"}))
    assert C.claim_accuracy(df).verdict == C.UNKNOWN


def test_rules_follow_the_joint_count():
    """A two-joint sweep: no rule asks for a third joint's column."""
    rows = [run(law, p, n=2) for law in ("FxNTSMC", "NFTSMC1", "NFTSMC2")
            for p in ("paper", "equal-gain")]
    rows += [run("FxNTSMC", "paper", ic=f"e{e}", studies="initial_condition", n=2, e0=e,
                 settle=1.0) for e in (0.5, 1.0, 2.0)]
    df = frame(*rows)
    delta = {f"{p}/{i}": 1.0 for p in ("paper", "equal-gain") for i in (1, 2)}
    verdicts = C.all_verdicts(df, delta)
    assert [v.verdict for v in verdicts] == [C.HOLDS, C.HOLDS, C.FAILS, C.HOLDS, C.FAILS]
    assert C._joint_norm(df.iloc[0]) == pytest.approx(math.sqrt(2) * 1e-3)
