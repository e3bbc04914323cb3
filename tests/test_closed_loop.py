"""The paper's scenario in closed loop: every law x parameter set x plant, recorded and measured.

The twelve 20-second cases (eight distinct runs: a baseline's two sets are one) and four on
the front/up branch are simulated once per session, two at a time, and recorded to MCAP
(tests/run_cache.py, shared with the other test files); the metrics are computed from the
files. The tests assert properties (finite,
bounded torque, the two plants agree) and pin this reproduction's headline results
(`HEADLINE`, `OBSERVER`), never the paper's numbers, each within the spread measured for it
(`HEADLINE_TOL`, `OBSERVER_TOL`): a 30 % change of any of them fails.
"""

from __future__ import annotations

import json
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from controllers import named_params
from cosim.loop import simulate, write_run
from cosim.recording import read_metadata, read_run
from cosim.scenario import Scenario, ScenarioError
from reports.metrics import metrics_from_mcap
from tests.metrics_numpy import compare, table4
from tests.run_cache import cached_recording

LAWS = ("FxNTSMC", "NFTSMC1", "NFTSMC2")
PSETS = ("paper", "equal-gain")
PLANTS = ("pybullet", "reference")
HOST = {"hostname": "test", "wall_clock_utc": "fixed"}


def _record(args) -> str:
    cache, scenario = args
    return str(cached_recording(cache, scenario, HOST))


def _record_all(cache, scenarios: list[Scenario]) -> list[str]:
    """The recordings of `scenarios` (tests/run_cache.py: each simulated once per session
    and code state, whichever test file or worker asks first), two at a time."""
    with ProcessPoolExecutor(max_workers=2) as pool:
        return list(pool.map(_record, [(cache, sc) for sc in scenarios]))


def _paper_scenario(law: str, pset: str, plant: str) -> Scenario:
    # The baselines have one parameter set under both names (controllers.params: only
    # FxNTSMC's B differs in equal-gain), so their equal-gain run is their paper run,
    # simulated once: test_the_baselines_equal_gain_run_is_their_paper_run checks that.
    if law != "FxNTSMC":
        pset = "paper"
    return Scenario(law=law, params=pset, plant=plant)


@pytest.fixture(scope="session")
def paper_runs(run_cache) -> dict[tuple[str, str, str], dict]:
    keys = [(law, pset, plant) for law in LAWS for pset in PSETS for plant in PLANTS]
    paths = dict(zip(keys, _record_all(run_cache, [_paper_scenario(*k) for k in keys]),
                     strict=True))
    metrics = {p: metrics_from_mcap(p) for p in set(paths.values())}
    out = {k: {"path": p, "metrics": metrics[p]} for k, p in paths.items()}
    summary = {f"{k[0]}/{k[1]}/{k[2]}": {m: v["metrics"][m] for m in
               ("rmse_ex", "rmse_ey", "rmse_ez", "rmse_e1", "rmse_e2", "rmse_e3")}
               for k, v in out.items()}
    print(json.dumps(summary, indent=1))
    return out


@pytest.mark.parametrize("law", ("NFTSMC1", "NFTSMC2"))
def test_the_baselines_equal_gain_run_is_their_paper_run(law):
    """What lets `paper_runs` simulate a baseline's equal-gain case as its paper case: the
    two names give the same parameters, and the same closed loop bit for bit (through the
    FMU, as the 20 s runs; 0.3 s: the loop is a deterministic function of the scenario's
    values, and the label is not one of them)."""
    assert named_params(law, "equal-gain") == named_params(law, "paper")
    a, b = (simulate(Scenario(law=law, params=p, duration_s=0.3), progress=False)
            for p in PSETS)
    assert a.completed and sorted(a.signals) == sorted(b.signals)
    for k in a.signals:
        assert np.array_equal(a.signals[k], b.signals[k]), k


@pytest.mark.parametrize("law", LAWS)
@pytest.mark.parametrize("pset", PSETS)
@pytest.mark.parametrize("plant", PLANTS)
def test_paper_scenario_runs_finite_and_bounded(paper_runs, law, pset, plant):
    run = paper_runs[(law, pset, plant)]
    m = run["metrics"]
    assert m["status"] == "completed", m["reason"]
    frames = read_run(run["path"])
    for df in frames.values():
        assert np.all(np.isfinite(df.to_numpy()))
    assert frames["/joint_state"]["t"].iloc[-1] == pytest.approx(19.999)
    assert len(frames["/joint_state"]) == 20000
    # a real actuator bound is not in the paper; this only catches a blown-up law
    assert max(m["peak_tau"]) < 5000.0


# Table 4's metrics of this reproduction (PyBullet, 10 substeps, via the FMU), measured
# 2026-12-21 (the nearest branch as on 2026-12-15; the front-up baselines' chattering floors
# had moved by up to 2 % since). Columns: RMSE over [2, 20] s of e_x, e_y, e_z (m) and e_1,
# e_2, e_3 (rad).
#   - baselines, nearest branch (the paper case): 1e-4 rad on joints 2, 3 but ~1e-2 rad on
#     joint 1, which they lose for a few seconds: near q1 = -pi the -2.2 q1^3 disturbance
#     term pushes joint 1's lumped uncertainty above their switching gain 13.1 rad/s^2;
#     e_y follows joint 1 (the tool swings about z).
#   - baselines, front-up branch: the uncertainty stays below 13.1, all joints ~3e-5-1e-4.
#   - FxNTSMC, paper set (B = 0.1): the reaching phase stalls (Phi = Gamma |e2|^(gamma-1)
#     -> 0 with B = 0.1 too small for |delta| ~ 13): errors of ~0.26 rad on both branches.
#   - FxNTSMC, equal-gain (B = 13.1): ~2e-5 rad, a chattering floor of the 1 ms sampling.
#   The baselines' equal-gain set is their paper set, so their rows are the same runs.
HEADLINE = {
    ("NFTSMC1", "nearest"): (8.19e-4, 1.04e-2, 2.70e-5, 1.40e-2, 1.25e-4, 2.09e-4),
    ("NFTSMC2", "nearest"): (6.11e-4, 7.82e-3, 2.03e-5, 1.05e-2, 8.27e-5, 1.41e-4),
    ("FxNTSMC/paper", "nearest"): (0.212, 0.123, 0.353, 0.263, 0.262, 0.276),
    ("FxNTSMC/equal-gain", "nearest"): (1.24e-5, 1.48e-5, 2.14e-5, 1.97e-5, 2.32e-5, 2.05e-5),
    ("NFTSMC1", "front-up"): (5.57e-5, 4.83e-5, 4.22e-5, 5.65e-5, 3.84e-5, 1.35e-4),
    ("NFTSMC2", "front-up"): (3.82e-5, 2.61e-5, 2.95e-5, 3.22e-5, 2.56e-5, 9.20e-5),
    ("FxNTSMC/paper", "front-up"): (0.157, 0.202, 0.0147, 0.264, 0.160, 0.264),
    ("FxNTSMC/equal-gain", "front-up"): (1.01e-5, 5.88e-6, 2.04e-5, 5.87e-6, 2.18e-5, 2.04e-5),
}
TABLE4_KEYS = ("rmse_ex", "rmse_ey", "rmse_ez", "rmse_e1", "rmse_e2", "rmse_e3")
# RMSE(delta_hat - delta) over [2, 20] s (rad/s^2), every joint. Paper set: the observer
# follows the smooth true delta closely. Equal-gain: the 13.1 rad/s^2 switching makes the
# true delta chatter through its 0.2 M ddq part, which no smooth estimate follows (~2.7).
OBSERVER = {"paper": 0.043, "equal-gain": 2.66}

# How far a run may be from its pin, relative, and why (measured 2026-12-21, issue 21).
# The runs are deterministic: a rerun gives the same file bit for bit
# (test_run_files_are_deterministic; the 20 s runs: the same metrics to the last bit), and
# the FMU and the in-process CasADi step give the same torques bit for bit
# (tests/test_fmu_parity.py; the 20 s runs: the same metrics to the last bit). What may move
# a value without a change of ours is the arithmetic of another platform or build of the
# pinned libraries (a libm or BLAS result a few ulp apart, PyBullet's solver). Measured
# stand-ins, as the largest relative change of any value of a row (SPREAD):
#   "ulp":       the initial state moved by 1e-12 rad (a few ulp of q), run 20 s;
#   "substeps":  the plant integrated in 20 substeps instead of 10 (a far larger change of
#                the arithmetic than any platform's: an upper bound);
#   "reference": the RK4 reference plant instead of PyBullet (the nearest-branch pins hold
#                for both plants; not run on the front-up branch).
# A row's tolerance covers its largest measured spread with a margin (1.5 x, plus the 0.5 %
# of rounding the pins to 3 digits) and stays at most MAX_TOL, so that a 30 % change of any
# headline value fails (test_the_pins_reject_a_30_percent_change).
SPREAD = {
    ("NFTSMC1", "nearest"): {"ulp": 5e-9, "substeps": 0.034, "reference": 0.011},
    ("NFTSMC2", "nearest"): {"ulp": 2e-12, "substeps": 0.024, "reference": 0.0068},
    ("FxNTSMC/paper", "nearest"): {"ulp": 4.1e-4, "substeps": 4.9e-4, "reference": 6.3e-4},
    ("FxNTSMC/equal-gain", "nearest"): {"ulp": 0.013, "substeps": 0.10, "reference": 0.047},
    ("NFTSMC1", "front-up"): {"ulp": 0.031, "substeps": 0.028},
    ("NFTSMC2", "front-up"): {"ulp": 0.10, "substeps": 0.11},
    ("FxNTSMC/paper", "front-up"): {"ulp": 9.8e-4, "substeps": 0.0033},
    ("FxNTSMC/equal-gain", "front-up"): {"ulp": 2.3e-7, "substeps": 0.034},
}
# (ulp: the largest of the initial state moved by +1e-12 rad, -1e-12 and +1e-11 where the
# first moved anything; substeps: 20, and 5 on the nearest baselines. The smooth cases hardly
# move; the chattering floors (equal-gain FxNTSMC, the front-up baselines at ~3e-5 rad) are
# sums over sign() switchings whose instants any last-bit change reshuffles: NFTSMC2 on the
# front-up branch moves 10 % for 1e-12 rad. Where the spread is below 1 %, 2 % is kept as a
# floor for what no stand-in here measures (e.g. another PyBullet build's solver).)
HEADLINE_TOL = {
    ("NFTSMC1", "nearest"): 0.06, ("NFTSMC2", "nearest"): 0.05,
    ("FxNTSMC/paper", "nearest"): 0.02, ("FxNTSMC/equal-gain", "nearest"): 0.16,
    ("NFTSMC1", "front-up"): 0.06, ("NFTSMC2", "front-up"): 0.18,
    ("FxNTSMC/paper", "front-up"): 0.02, ("FxNTSMC/equal-gain", "front-up"): 0.06,
}
# The observer's pins stand for every joint, both plants and both branches at once: their
# spread is the largest distance of any of those values (and of the ulp, substeps and
# reference runs above) from the pin: 0.0427 .. 0.0433 and 2.655 .. 2.678.
OBSERVER_SPREAD = {"paper": 0.0073, "equal-gain": 0.0069}
OBSERVER_TOL = {"paper": 0.02, "equal-gain": 0.02}
MAX_TOL = 0.2
PIN_ROUNDING = 0.005


def _off_pin(got, pinned, tol: float) -> list[int]:
    """The indices of `got` farther than `tol` (relative) from `pinned`."""
    return [i for i, (g, p) in enumerate(zip(got, pinned, strict=True))
            if not abs(g - p) <= tol * abs(p)]


@pytest.fixture(scope="module")
def front_up_runs(run_cache) -> dict[tuple[str, str], dict]:
    """The paper case on the front/up IK branch (the `ik_branch` study): the four distinct
    runs (the baselines' two sets are one set), PyBullet, simulated once per session."""
    keys = [("FxNTSMC", "paper"), ("FxNTSMC", "equal-gain"), ("NFTSMC1", "paper"),
            ("NFTSMC2", "paper")]
    paths = _record_all(run_cache, [Scenario(law=law, params=pset, ik_branch="front-up")
                                    for law, pset in keys])
    return {k: {"path": p, "metrics": metrics_from_mcap(p)}
            for k, p in zip(keys, paths, strict=True)}


def _headline_key(law, pset):
    return f"{law}/{pset}" if law == "FxNTSMC" else law


@pytest.mark.parametrize("plant", PLANTS)
@pytest.mark.parametrize("law, pset", [(law, pset) for law in LAWS for pset in PSETS])
def test_headline_results_nearest_branch(paper_runs, law, pset, plant):
    m = paper_runs[(law, pset, plant)]["metrics"]
    row = (_headline_key(law, pset), "nearest")
    got = [m[k] for k in TABLE4_KEYS]
    assert _off_pin(got, HEADLINE[row], HEADLINE_TOL[row]) == [], (got, HEADLINE[row])


@pytest.mark.parametrize("law, pset", [("FxNTSMC", "paper"), ("FxNTSMC", "equal-gain"),
                                       ("NFTSMC1", "paper"), ("NFTSMC2", "paper")])
def test_headline_results_front_up_branch(front_up_runs, law, pset):
    m = front_up_runs[(law, pset)]["metrics"]
    assert m["status"] == "completed", m["reason"]
    row = (_headline_key(law, pset), "front-up")
    got = [m[k] for k in TABLE4_KEYS]
    assert _off_pin(got, HEADLINE[row], HEADLINE_TOL[row]) == [], (got, HEADLINE[row])


def test_the_pins_reject_a_30_percent_change():
    """The checking function the headline tests use, on the pins themselves: each pinned
    value passes, the same value 30 % higher or lower fails (one value at a time), and
    every tolerance covers its measured spread and stays below MAX_TOL."""
    assert set(HEADLINE_TOL) == set(HEADLINE) == set(SPREAD)
    for row, pinned in HEADLINE.items():
        tol = HEADLINE_TOL[row]
        assert 1.5 * max(SPREAD[row].values()) + PIN_ROUNDING <= tol <= MAX_TOL, row
        assert _off_pin(pinned, pinned, tol) == []
        for i in range(len(pinned)):
            for factor in (1.3, 0.7):
                moved = list(pinned)
                moved[i] *= factor
                assert _off_pin(moved, pinned, tol) == [i], (row, i, factor)
    for pset, pinned in OBSERVER.items():
        tol = OBSERVER_TOL[pset]
        assert 1.5 * OBSERVER_SPREAD[pset] + PIN_ROUNDING <= tol <= MAX_TOL, pset
        assert _off_pin([pinned * 1.3], [pinned], tol) == [0]
        assert _off_pin([pinned * 0.7], [pinned], tol) == [0]


def test_the_pins_tell_the_cases_apart():
    """Within their tolerances, the baselines on the two branches, and FxNTSMC with the
    two sets, fall in disjoint bands on their worst joint."""
    def band(key):
        worst, tol = max(HEADLINE[key][3:]), HEADLINE_TOL[key]
        return worst * (1 - tol), worst * (1 + tol)

    for a, b in ((("NFTSMC2", "nearest"), ("NFTSMC2", "front-up")),
                 (("FxNTSMC/paper", "nearest"), ("FxNTSMC/equal-gain", "nearest")),
                 (("NFTSMC1", "nearest"), ("NFTSMC2", "front-up"))):
        (lo_a, hi_a), (lo_b, hi_b) = band(a), band(b)
        assert hi_a < lo_b or hi_b < lo_a, (a, b)


def test_table4_from_the_raw_channels(paper_runs):
    """Table 4's window [2, 20] s of the headline run (FxNTSMC, equal-gain), recomputed with
    numpy from the raw MCAP channels (tests/metrics_numpy.py: mcap's own reader, none of our
    code), equals `fxsmc metrics` in every key. (One run: reading 20 s message by message
    costs seconds; tests/test_metrics_independent.py covers the other laws on short runs.)"""
    run = paper_runs[("FxNTSMC", "equal-gain", "pybullet")]
    mine = table4(run["path"], (2.0, 20.0))
    assert mine["window_s"] == [2.0, pytest.approx(19.999, abs=1e-12)]
    compare(mine, run["metrics"])


def _joint_error(path):
    frames = read_run(path)
    t = frames["/joint_state"]["t"].to_numpy()
    q = frames["/joint_state"][[f"q[{i}]" for i in (1, 2, 3)]].to_numpy()
    q_d = frames["/reference"][[f"q_d[{i}]" for i in (1, 2, 3)]].to_numpy()
    return t, q - q_d


@pytest.mark.parametrize("branch", ("nearest", "front-up"))
def test_fxntsmc_with_the_papers_gains_stalls(paper_runs, front_up_runs, branch):
    """With Table 3's B = 0.1 the proposed law does not converge: no joint settles, every
    joint still errs by more than 0.1 rad (100 x the settling tolerance) in the last second,
    and over 17 s the error shrinks by less than a factor of 2 (measured: ~0.32 -> ~0.23
    rad), while Eq. 23 promises the surface in 1.87 s. The equal-gain run of the same case
    settles on every joint within 2 s and stays below 1e-3 rad in the last second."""
    runs = {"paper": paper_runs[("FxNTSMC", "paper", "pybullet")],
            "equal-gain": paper_runs[("FxNTSMC", "equal-gain", "pybullet")]}
    if branch == "front-up":
        runs = {p: front_up_runs[("FxNTSMC", p)] for p in PSETS}
    m = runs["paper"]["metrics"]
    assert m["settle_s"] == [None, None, None]
    t, e = _joint_error(runs["paper"]["path"])
    early = np.abs(e[(t >= 2.0) & (t < 3.0)]).mean(axis=0)
    late = np.abs(e[t >= 19.0]).mean(axis=0)
    assert np.all(late > 0.1) and np.all(late > 0.5 * early), (early, late)
    good = runs["equal-gain"]["metrics"]
    assert all(s is not None and s < 2.0 for s in good["settle_s"]), good["settle_s"]
    t, e = _joint_error(runs["equal-gain"]["path"])
    assert np.all(np.abs(e[t >= 19.0]) < 1e-3)


@pytest.mark.parametrize("pset", PSETS)
def test_observer_error_both_sets(paper_runs, front_up_runs, pset):
    """The FxDO's error on every joint, both branches and plants, within OBSERVER_TOL of
    OBSERVER."""
    runs = [paper_runs[("FxNTSMC", pset, plant)] for plant in PLANTS]
    runs.append(front_up_runs[("FxNTSMC", pset)])
    for run in runs:
        obs = run["metrics"]["observer_rmse"]
        assert len(obs) == 3 and _off_pin(obs, [OBSERVER[pset]] * 3, OBSERVER_TOL[pset]) == [], obs
    for law in ("NFTSMC1", "NFTSMC2"):  # no observer, no number
        assert paper_runs[(law, pset, "pybullet")]["metrics"]["observer_rmse"] is None


TOL_REL, TOL_ABS = 0.10, 1e-6


@pytest.mark.parametrize("law", LAWS)
@pytest.mark.parametrize("pset", PSETS)
def test_the_two_plants_agree_on_table4(paper_runs, law, pset):
    """PyBullet (semi-implicit Euler, 0.1 ms) vs the RK4 reference, closed loop.

    Tolerance: 10 % of the larger value plus 1e-6 (rad or m). Measured: within 1 % for
    every metric above 1e-4; the largest gap, ~5 %, is on the equal-gain FxNTSMC's
    residual of ~1e-5, which is set by chattering: the sign() terms switch at slightly
    different instants in the two integrators. The companion test below shows that a
    plant fault (the disturbance left out) moves these metrics far beyond this tolerance.
    """
    a = paper_runs[(law, pset, "pybullet")]["metrics"]
    b = paper_runs[(law, pset, "reference")]["metrics"]
    for key in ("rmse_ex", "rmse_ey", "rmse_ez", "rmse_e1", "rmse_e2", "rmse_e3"):
        tol = TOL_REL * max(a[key], b[key]) + TOL_ABS
        assert abs(a[key] - b[key]) <= tol, (key, a[key], b[key])


def test_the_agreement_tolerance_catches_a_plant_fault(paper_runs):
    """The same comparison against a plant without the paper's disturbance must fail."""
    good = paper_runs[("NFTSMC2", "paper", "pybullet")]["metrics"]
    faulty = simulate(Scenario(law="NFTSMC2", disturbance_scale=0.0), progress=False)
    assert faulty.completed
    s = faulty.signals
    e = s["q"] - s["q_d"]
    window = faulty.t >= 2.0
    rmse = np.sqrt(np.mean(e[window] ** 2, axis=0))
    failures = [k for k, v in zip(("rmse_e1", "rmse_e2", "rmse_e3"), rmse, strict=True)
                if abs(good[k] - v) > TOL_REL * max(good[k], v) + TOL_ABS]
    assert failures, (good, rmse)


def test_mcap_round_trip_equals_the_loop(tmp_path):
    scenario = Scenario(law="FxNTSMC", duration_s=0.3)
    result = simulate(scenario, progress=False)
    path = write_run(result, tmp_path / "run.mcap", host=HOST)
    frames = read_run(path)
    checks = {"/joint_state": ("q", "dq"), "/reference": ("q_d", "dq_d", "ddq_d"),
              "/control": ("tau", "s", "a_cmd"), "/observer": ("v2_hat", "delta_hat"),
              "/uncertainty": ("delta", "ddq"), "/ee": ("x", "x_d")}
    for topic, names in checks.items():
        df = frames[topic]
        assert np.array_equal(df["t"].to_numpy(), result.t)
        for name in names:
            width = result.signals[name].shape[1]
            cols = [f"{name}[{i + 1}]" for i in range(width)]
            assert np.array_equal(df[cols].to_numpy(), result.signals[name]), (topic, name)
    meta = read_metadata(path)["fxsmc.run"]
    assert meta["scenario"] == scenario.to_dict()
    assert meta["status"]["status"] == "completed"
    assert "pybullet" in meta["versions"] and meta["git_commit"]


def test_true_uncertainty_is_consistent_with_the_plant(tmp_path):
    """delta = ddq - (Z u + A): rebuilt from the nominal model, it matches the recording."""
    from controllers.nominal import NominalModel
    from plant.robot import TABLE2_ARM
    from plant.urdf import write_urdf

    result = simulate(Scenario(law="NFTSMC1", duration_s=0.05), progress=False)
    nom = NominalModel.from_urdf(write_urdf(TABLE2_ARM))
    s = result.signals
    for k in range(0, 50, 7):
        q, dq, tau = s["q"][k], s["dq"][k], s["tau"][k]
        m = 0.8 * np.array(nom.mass(q))
        rhs = tau - 0.8 * (np.array(nom.coriolis(q, dq)).ravel() + np.array(nom.gravity(q)).ravel())
        zu_plus_a = np.linalg.solve(m, rhs)
        assert np.allclose(s["delta"][k], s["ddq"][k] - zu_plus_a, rtol=1e-9, atol=1e-9)


def test_the_law_runs_on_a_six_dof_arm():
    # The paper's friction/disturbance coefficients are sized for the 15-34 kg links of
    # Table 2; on the generated arm's 2-4 kg links they exceed what (qbar + B) = 13.1 rad/s^2
    # can dominate, so this check runs with the model uncertainty (s = 0.2) only.
    scenario = Scenario(law="NFTSMC1", robot="arm6", reference="joint-sine", ic="on-path",
                        duration_s=3.0, disturbance_scale=0.0)
    result = simulate(scenario, progress=False)
    assert result.completed, result.reason
    assert result.signals["q"].shape == (3000, 6)
    err = result.signals["q"] - result.signals["q_d"]
    assert np.all(np.isfinite(result.signals["tau"]))
    assert np.max(np.abs(err[-500:])) < 1e-2
    fx = simulate(Scenario(law="FxNTSMC", params="equal-gain", robot="arm6",
                           reference="joint-sine", ic="on-path", duration_s=1.0,
                           disturbance_scale=0.0),
                  progress=False)
    assert fx.completed and fx.signals["v2_hat"].shape == (1000, 6)


# --- the scenario type ---------------------------------------------------------------------

def test_scenario_defaults_are_the_papers():
    s = Scenario()
    assert (s.law, s.params, s.ic, s.uncertainty_scale, s.duration_s, s.step_s, s.substeps) == (
        "FxNTSMC", "paper", "paper", 0.2, 20.0, 1e-3, 10)
    assert s.initial_position(None) == (-1.6, -1.0, -0.5)
    assert Scenario.from_dict(s.to_dict()) == s


@pytest.mark.parametrize("data, fragment", [
    ({"lawz": "FxNTSMC"}, "scenario.lawz: unknown key"),
    ({"law": "PID"}, "scenario.law: 'PID' is not one of"),
    ({"step_s": -1e-3}, "scenario.step_s: must be a finite number > 0"),
    ({"substeps": 0}, "scenario.substeps: must be an integer >= 1"),
    ({"substeps": 2.5}, "scenario.substeps"),
    ({"uncertainty_scale": 1.0}, "scenario.uncertainty_scale: 1.0 must satisfy"),
    ({"uncertainty_scale": "0.2"}, "scenario.uncertainty_scale: must be a finite number"),
    ({"ic": "custom"}, "scenario.q0_rad: required"),
    ({"q0_rad": [0, 0, 0]}, "scenario.q0_rad: given but ic is 'paper'"),
    ({"robot": "arm6"}, "scenario.reference: 'circle' needs robot arm3"),
    ({"param_overrides": {"beta": "x"}}, "scenario.param_overrides.beta"),
])
def test_scenario_rejects_bad_input_with_the_key_path(data, fragment):
    with pytest.raises(ScenarioError, match=fragment.replace("(", r"\(")):
        Scenario.from_dict(data)


def test_scenario_reports_every_problem_at_once():
    with pytest.raises(ScenarioError) as info:
        Scenario.from_dict({"step_s": 0, "substeps": 0, "law": "x"})
    assert len(info.value.problems) == 3


def test_run_files_are_deterministic(tmp_path):
    paths = []
    for i in range(2):
        r = simulate(Scenario(law="FxNTSMC", duration_s=0.2), progress=False)
        paths.append(write_run(r, tmp_path / f"r{i}.mcap", host=HOST))
    a, b = (Path(p).read_bytes() for p in paths)
    assert a == b
