"""Computed-torque control (CTC, not in the paper): its torque, its error dynamics, the rule
of its two parameter sets, and its closed-loop headline in the paper case.

Independent computations: pinocchio's RNEA on the arm scaled by (1 - s) (the law's
nominal model is adam's), the analytic solution of the critically damped error equation,
and the baselines' own step functions for the peak torque the `equal-gain` set matches.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from scipy.optimize import brentq

from controllers import build_law, named_params
from controllers.params import CTC_OMEGA, CTCParams
from plant._common import load_pinocchio
from plant.trajectory import PAPER_INITIAL_STATE_RAD, paper_reference

# The baselines' settling times (|e| <= 1e-3 rad for good) of joints 2 and 3 in the paper
# case, measured from `fxsmc run --law NFTSMC1/NFTSMC2` (0.617, 0.626; 0.552, 0.565 s);
# joint 1 never settles under the disturbance. CTC's `paper` set is matched to their mean.
BASELINE_SETTLE_S = (0.617 + 0.626 + 0.552 + 0.565) / 4.0
SETTLE_TOL_RAD = 1e-3


def test_torque_is_rnea_of_the_scaled_model(arm3_urdf_text):
    """tau = M^ a_cmd + C^ dq + G^ = (1 - s) RNEA(q, dq, a_cmd) with
    a_cmd = ddq_d - K_d (dq - dq_d) - K_p (q - q_d)."""
    lf = build_law("CTC", arm3_urdf_text)
    model = load_pinocchio(arm3_urdf_text)
    data = model.createData()
    rng = np.random.default_rng(24)
    worst = 0.0
    for _ in range(50):
        p = CTCParams(Kp=rng.uniform(1, 400), Kd=rng.uniform(1, 40),
                      uncertainty_scale=rng.uniform(0, 0.5))
        q, dq, qd, dqd, ddqd = (rng.uniform(-3, 3, 3) for _ in range(5))
        x_next, tau, diag = lf.step(np.zeros(0), q, dq, qd, dqd, ddqd, 0.0, 1e-3,
                                    np.array(p.to_vector()))
        a = ddqd - p.Kd * (dq - dqd) - p.Kp * (q - qd)
        ref = (1 - p.uncertainty_scale) * pin.rnea(model, data, q, dq, a)
        worst = max(worst, float(np.max(np.abs(np.ravel(tau) - ref)) / np.max(np.abs(ref))))
        d = np.ravel(diag)
        assert np.allclose(d[3:], a, rtol=1e-12, atol=1e-12)  # a_cmd
        assert np.allclose(d[:3], (dq - dqd) + p.Kp / p.Kd * (q - qd), rtol=1e-12, atol=1e-12)
        assert x_next.numel() == 0
    assert worst < 1e-10, worst
    assert lf.nx == 0 and lf.state_names == ()
    assert lf.diag_names == ("s[1]", "s[2]", "s[3]", "a_cmd[1]", "a_cmd[2]", "a_cmd[3]")


def _critically_damped(w, e0, de0, t):
    return (e0 + (de0 + w * e0) * t) * np.exp(-w * t)


def test_on_the_nominal_plant_the_error_is_the_critically_damped_solution(arm3_urdf_text):
    """s = 0, no disturbance, the law evaluated continuously (at every RK4 stage): the arm's
    true dynamics (pinocchio's ABA) give e(t) = (e0 + (de0 + w e0) t) exp(-w t) per joint.
    A sign error in e or in the gains, or a nominal model unlike the plant, breaks it."""
    w = 8.0
    lf = build_law("CTC", arm3_urdf_text)
    theta = np.array(named_params("CTC", "equal-gain", uncertainty_scale=0.0).to_vector())
    assert math.isclose(theta[0], w * w) and math.isclose(theta[1], 2 * w)
    model = load_pinocchio(arm3_urdf_text)
    data = model.createData()

    def qd_of(t):  # a smooth reference with all three derivatives
        om = np.array([0.7, 1.1, 1.5])
        return (0.5 * np.sin(om * t), 0.5 * om * np.cos(om * t), -0.5 * om**2 * np.sin(om * t))

    def f(t, y):
        q, dq = y[:3], y[3:]
        qd, dqd, ddqd = qd_of(t)
        _, tau, _ = lf.step(np.zeros(0), q, dq, qd, dqd, ddqd, t, 1e-3, theta)
        return np.concatenate([dq, pin.aba(model, data, q, dq, np.ravel(tau))])

    q0 = np.array([0.4, -0.3, 0.6])
    y = np.concatenate([q0, np.array([0.2, 0.0, -0.5])])
    e0, de0 = y[:3] - qd_of(0.0)[0], y[3:] - qd_of(0.0)[1]
    h, worst = 1e-3, 0.0
    for k in range(1500):
        t = k * h
        k1 = f(t, y)
        k2 = f(t + h / 2, y + h / 2 * k1)
        k3 = f(t + h / 2, y + h / 2 * k2)
        k4 = f(t + h, y + h * k3)
        y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        e = y[:3] - qd_of(t + h)[0]
        worst = max(worst, float(np.max(np.abs(e - _critically_damped(w, e0, de0, t + h)))))
    assert worst < 1e-8, worst
    assert np.max(np.abs(e)) < 1e-3 * np.max(np.abs(e0))  # and it did converge


def _paper_case_start():
    ref = paper_reference()
    qd, dqd, ddqd = (np.ravel(v) for v in ref.at(0.0))
    return np.asarray(PAPER_INITIAL_STATE_RAD, float), np.zeros(3), qd, dqd, ddqd


def _settle(w, e0, de0) -> float:
    t = np.linspace(0.0, 5.0, 500001)
    outside = np.nonzero(np.abs(_critically_damped(w, e0, de0, t)) > SETTLE_TOL_RAD)[0]
    return float(t[min(outside[-1] + 1, len(t) - 1)]) if len(outside) else 0.0


def test_the_paper_set_is_matched_to_the_baselines_convergence():
    """`paper`: the nominal error from the paper's initial error settles on its slowest
    joint at the baselines' mean settling time (16.15 rad/s, rounded to 16)."""
    q0, dq0, qd, dqd, _ = _paper_case_start()
    e0, de0 = q0 - qd, dq0 - dqd
    w = brentq(lambda w: max(_settle(w, a, b) for a, b in zip(e0, de0, strict=True))
               - BASELINE_SETTLE_S, 5.0, 100.0, xtol=1e-4)
    assert round(w) == CTC_OMEGA["paper"], w
    p = named_params("CTC", "paper")
    assert (p.Kp, p.Kd) == (CTC_OMEGA["paper"] ** 2, 2 * CTC_OMEGA["paper"])


def test_the_equal_gain_set_is_matched_to_the_baselines_peak_torque(arm3_urdf_text):
    """`equal-gain`: CTC's largest |tau| at t = 0 equals the baselines' (their peak torque
    in the paper case is the first sample's, computed here by their own step functions)."""
    q0, dq0, qd, dqd, ddqd = _paper_case_start()

    def tau0(law, p) -> float:
        lf = build_law(law, arm3_urdf_text)
        _, tau, _ = lf.step(np.zeros(lf.nx), q0, dq0, qd, dqd, ddqd, 0.0, 1e-3,
                            np.array(p.to_vector()))
        return float(np.max(np.abs(np.ravel(tau))))

    peak = max(tau0(law, named_params(law, "paper")) for law in ("NFTSMC1", "NFTSMC2"))
    assert 1400 < peak < 1450  # the 1417 / 1424 N m the recordings show at t = 0
    w = brentq(lambda w: tau0("CTC", named_params("CTC", Kp=w * w, Kd=2 * w)) - peak,
               1.0, 100.0, xtol=1e-4)
    assert round(w) == CTC_OMEGA["equal-gain"], w
    assert tau0("CTC", named_params("CTC", "equal-gain")) <= peak


@pytest.fixture(scope="module")
def ctc_paper_metrics(tmp_path_factory):
    from cosim.loop import simulate, write_run
    from cosim.scenario import Scenario
    from reports.metrics import metrics_from_mcap

    out = tmp_path_factory.mktemp("ctc") / "run.mcap"
    write_run(simulate(Scenario(law="CTC", params="paper"), progress=False), str(out),
              host={"hostname": "test", "wall_clock_utc": "fixed"})
    return metrics_from_mcap(out)


# Measured on the PyBullet plant, paper case (s = 0.2), `paper` set (w = 16 rad/s):
# ||RMSE(e1, e2, e3)|| = 0.0557 rad, between the baselines' 0.0105 ... 0.0140 rad and above,
# peak |tau| 5302 N m (joint 2, at t = 0), no joint within 1e-3 rad: the 20 % model error
# and the disturbance leave a steady error that only K_p reduces. Pinned within a factor 3.
CTC_HEADLINE = {"rmse_joint_norm": 0.0557, "peak_tau_max": 5302.0}


def test_ctc_paper_case_headline(ctc_paper_metrics):
    m = ctc_paper_metrics
    assert m["status"] == "completed", m["reason"]
    norm = math.sqrt(sum(m[f"rmse_e{i}"] ** 2 for i in (1, 2, 3)))
    assert CTC_HEADLINE["rmse_joint_norm"] / 3 < norm < 3 * CTC_HEADLINE["rmse_joint_norm"]
    # its peak torque is the first sample's, far from a factor 3 of anything else
    assert abs(max(m["peak_tau"]) / CTC_HEADLINE["peak_tau_max"] - 1) < 0.05
    assert m["observer_rmse"] is None  # no observer
    assert max(m["chattering"]) < 100  # no switching term: smooth torque


def test_the_verdicts_say_the_comparison_against_ctc():
    """The accuracy and chattering verdicts add FxNTSMC vs CTC per set, and their rule
    (against the paper's baselines) is unchanged by it."""
    from reports import claims as C
    from tests.test_claims import frame, paper_case, run

    rows = paper_case(fx_paper={"rmse": 1e-4, "chattering": 1.0},
                      fx_equal={"rmse": 1e-4, "chattering": 1.0})
    without = [C.claim_accuracy(frame(*rows)), C.claim_chattering(frame(*rows))]
    ctc = [run("CTC", "paper", rmse=2e-2, chattering=0.5),
           run("CTC", "equal-gain", rmse=5e-5, chattering=0.5)]
    acc, chat = C.claim_accuracy(frame(*rows, *ctc)), C.claim_chattering(frame(*rows, *ctc))
    assert (acc.verdict, chat.verdict) == (without[0].verdict, without[1].verdict)
    for v in without:
        assert "computed-torque" not in v.evidence
    assert "Against computed-torque control (not in the paper)" in acc.evidence
    assert "paper sets: FxNTSMC 1.73e-4 vs CTC 0.0346 (below it)" in acc.evidence
    assert "equal-gain sets: FxNTSMC 1.73e-4 vs CTC 8.66e-5 (not below it)" in acc.evidence
    assert "paper sets: FxNTSMC 3.00 vs CTC 1.50 (not below it)" in chat.evidence


def test_table4_lists_ctc_with_a_not_in_the_paper_row(tmp_path):
    from reports.report import table4_rows
    from reports.tables import table4_markdown
    from tests.test_claims import frame, run

    df = frame(*[run(law, "paper") for law in ("NFTSMC1", "NFTSMC2", "FxNTSMC", "CTC")])
    md = table4_markdown(df)
    assert "| CTC | paper | not in the paper | — | — | — | — | — |" in md
    # one format per column: the paper's e-4 values make the column scientific
    assert "| CTC | ours (paper) | 1.00e-3 |" in md
    html_rows = [r for r in table4_rows(df) if r["law"] == "CTC"]
    assert html_rows[0]["source"] == "not in the paper" and set(html_rows[0]["values"]) == {"—"}
    assert html_rows[1]["source"] == "ours, paper"
    # without a CTC run the paper's three laws stay as they were, and no CTC row appears
    assert "CTC" not in table4_markdown(df[df["law"] != "CTC"])
