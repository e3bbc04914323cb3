"""A delay of one step in our loop (`delay_steps=1`, cosim/sensor.py) against a Jacobi
co-simulation master: fmpy 0.3.32's `simulate_ssp` of today's `.ssp` (`fxsmc system build`,
`cosim.system_run.run_ssp`), which is one step late.

fmpy's loop initialises every connector to 0.0 and applies no connection before the first
fmi2DoStep, so Plant.fmu takes [t_0, t_1] with tau = 0.0 (our k < d torque), and from then
on the plant holds the law's output read after the law's previous step. The schedules
differ in two things no choice of the k < d torque removes:
- the law's inputs are fmpy's 0.0 connectors at its first step, so the torque held over
  [t_1, t_2] is the law evaluated at q = dq = q_d = ... = 0 (ours: tau_0 from q(t_0));
- the output read after fmi2DoStep(t_k) holds the law's state after that step,
  g(x_{k+1}, u_k) (ours: g(x_k, u_k)); no difference for a law without state (NFTSMC1,
  NFTSMC2, CTC), a different observer for FxNTSMC.
So for a stateless law our d = 1 loop with a controller whose first step sees zeros (what
fmpy's connectors hold) is fmpy's run step for step (to the plants' agreement, Plant.fmu's
RK4 in C against pinocchio's in Python: tests/test_system_loop.py), and our plain d = 1
run differs from it by the one torque of [t_1, t_2] only, which the sliding mode then
carries: measured over [0.5, 2] s, the Table 4 metrics of d = 1 are fmpy's to 2.7 % (NFTSMC1)
where d = 0 is 96 % away (chattering; Table 4's 20 s: 1.4 % against 98 % for NFTSMC1, 2.3 %
against 97 % for NFTSMC2, 0.02 % against 0.06 % for CTC). FxNTSMC: its tracking RMSEs
are within 0.8 % for both d = 0 and d = 1 (fmpy's observer reads its state after the step,
so its estimates are those of d = 0: observer RMSE 0.043 against d = 0's 0.043 and d = 1's
0.066 rad/s^2 on joint 1).
"""

from __future__ import annotations

import numpy as np
import pytest

from cosim.loop import simulate
from cosim.master import fmu_controller
from cosim.scenario import Scenario
from cosim.system_build import build_system
from cosim.system_run import run_result, run_ssp
from reports.metrics import metrics_from_result
from reports.system_report import worst_difference
from tests.test_system_loop import parts  # noqa: F401 - the fixture


class FirstStepOnZeros:
    """The law as fmpy's Jacobi loop drives it at its first step: every input 0.0."""

    def __init__(self, inner) -> None:
        self.inner, self.n, self.diag_names = inner, inner.n, inner.diag_names
        self.k = 0

    def reset(self, q0, dq0) -> None:
        self.inner.reset(q0, dq0)
        self.k = 0

    def step(self, t, q, dq, q_d, dq_d, ddq_d):
        if self.k == 0:
            q, dq, q_d, dq_d, ddq_d = (np.zeros(self.n) for _ in range(5))
        self.k += 1
        return self.inner.step(t, q, dq, q_d, dq_d, ddq_d)

    def close(self) -> None:
        self.inner.close()


def _series(run, base: str) -> np.ndarray:
    return np.column_stack([run.values[f"{base}[{i}]"] for i in (1, 2, 3)])


@pytest.fixture(scope="module")
def nftsmc1(tmp_path_factory, parts):  # noqa: F811
    sc = Scenario(law="NFTSMC1", plant="reference", via="fmu", duration_s=2.0)
    ssp, _ = build_system(sc, tmp_path_factory.mktemp("jacobi"), **parts)
    return sc, run_ssp(ssp)


def test_one_step_delay_is_fmpys_jacobi_run_step_for_step(nftsmc1):
    """0.5 s of the stateless NFTSMC1: fmpy's rows at t_1 .. (the values after the step
    from t_{k-1}) against our d = 1 run with fmpy's zero inputs at the law's first step."""
    sc, jac = nftsmc1
    sc = Scenario(**{**sc.to_dict(), "duration_s": 0.5, "delay_steps": 1})
    ours = simulate(sc, controller=FirstStepOnZeros(fmu_controller(sc)), progress=False)
    s = ours.signals
    k = s["tau"].shape[0]
    tau_j, q_j = _series(jac, "law.tau")[:k - 1], _series(jac, "plant.q")[:k - 1]
    # the torque over [t_0, t_1] is 0.0 in both (fmpy's connector: q(t_1) is the same)
    assert s["tau"][0].tolist() == [0.0, 0.0, 0.0]
    assert np.max(np.abs(s["q"][1] - q_j[0])) <= 1e-15
    # then every torque the plant holds, and the plant's state, follow fmpy's
    assert np.max(np.abs(s["tau"][1:] - tau_j)) <= 1e-9
    assert np.max(np.abs(s["q"][1:] - q_j)) <= 1e-12
    # without the zeros, only the torque over [t_1, t_2] differs at first: ours is tau_0
    plain = simulate(sc, progress=False).signals
    undelayed = simulate(Scenario(**{**sc.to_dict(), "delay_steps": 0}), progress=False)
    assert plain["tau"][1].tolist() == undelayed.signals["tau"][0].tolist()
    assert np.max(np.abs(plain["tau"][1] - tau_j[0])) > 100.0
    assert plain["tau"][2].tolist() == s["tau"][2].tolist()


def test_one_step_delay_gives_the_jacobi_runs_metrics_where_no_delay_does_not(nftsmc1):
    """The metrics over [0.5, 2] s (measured: d = 1 within 2.7 % of fmpy's Jacobi run,
    d = 0 96 % away; the difference left is the torque of [t_1, t_2], module docstring)."""
    sc, jac = nftsmc1
    window = (0.5, 2.0)
    m_jac = metrics_from_result(run_result(jac, sc, 3), window)
    m0 = metrics_from_result(simulate(sc, progress=False), window)
    m1 = metrics_from_result(simulate(Scenario(**{**sc.to_dict(), "delay_steps": 1}),
                                      progress=False), window)
    assert m1["status"] == m_jac["status"] == "completed"
    worst0, diff0 = worst_difference(m_jac, m0)
    worst1, diff1 = worst_difference(m_jac, m1)
    assert diff0 > 0.5, (worst0, diff0)
    assert diff1 <= 0.04, (worst1, diff1)
