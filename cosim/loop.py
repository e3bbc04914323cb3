"""The closed loop: law + plant + reference + disturbance, recorded to MCAP.

One communication step k (t_k = k h):
    1. measure q_k, dq_k from the plant; reference q_d, dq_d, ddq_d at t_k
    2. the controller gives tau_k (held over [t_k, t_k + h]) and its diagnostics
    3. the plant integrates h in `substeps` internal steps with tau_k - (f_r + tau_d)
With an implementation effect on (`Scenario.effects_on`, cosim/sensor.py) the controller
steps on the measured (q_m, dq_m) of `cosim.sensor.MeasurementChain` instead of the true
state (also at `reset`: its initial state is formed from the measurement of t_0), and the
plant holds tau_{k-d} (zeros for k < d; `cosim.sensor.TorqueDelay`); the recording's
`tau` is the torque the plant held, with the law's diagnostics of that torque (s, a_cmd,
the observer's), and a channel `/measured` holds (q_m, dq_m). Every
effect off: none of this runs, and the run is the one it was before they existed.
    4. record: the state and reference at t_k, tau_k, s_k, the observer estimate used for
       tau_k, the true lumped uncertainty delta_k = ddq_k - (Z u + A)_k with ddq_k the
       plant's true acceleration at t_k (pin.aba on the applied torque), the tool position.
       With an effect on, (Z u + A) is the law's command from the measured state of d steps
       earlier, so delta also holds the measurement's error and the delay: what the
       observer had to estimate, not the plant's uncertainty alone (the channel's
       description is kept, so that the recordings of runs without effects stay the same).
A run stops early, with status "diverged" and a reason, when the torque or the state becomes
non-finite, |dq| exceeds the scenario's bound, or the controller refuses a step
(`cosim.parts.StepRefused`: an FMU's fmi2Discard or fmi2Error, e.g. the glue refusing a
torque that is not finite); what was simulated until then is recorded.

The controller is anything with `reset(q0, dq0)` and `step(t, q, dq, q_d, dq_d, ddq_d) ->
(tau, diag)`: `cosim.parts.PythonController` calls the CasADi step function in process;
`cosim.master.FMUController` drives an FMU. The loop imports both; neither imports the loop.
"""

from __future__ import annotations

import math
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from cosim.parts import (
    PythonController,
    StepRefused,
    arm_for,
    disturbance_for,
    law_params,
    plant_urdf_for,
    reference_for,
)
from cosim.scenario import Scenario
from plant._common import PlantInputError, load_pinocchio

STATUS_COMPLETED = "completed"
STATUS_DIVERGED = "diverged"

# Packages whose versions go into every recording's metadata.
PROVENANCE_PACKAGES = ("fxsmc", "numpy", "pandas", "pybullet", "pin", "casadi", "adam-robotics",
                       "fmpy", "mcap", "zstandard")


@dataclass
class RunResult:
    """What a run produced (also what the MCAP file holds)."""

    scenario: Scenario
    status: str
    reason: str
    t: np.ndarray
    signals: dict[str, np.ndarray] = field(default_factory=dict)  # name -> (K, width)
    wall_s: float = 0.0

    @property
    def completed(self) -> bool:
        return self.status == STATUS_COMPLETED

    def status_record(self) -> dict[str, Any]:
        """The metadata's ``status`` record of the run's recording (`write_run`)."""
        return {"status": self.status, "reason": self.reason, "steps": int(self.t.shape[0]),
                "t_end_s": float(self.t[-1]) if self.t.size else 0.0}

    def frames(self) -> dict[str, Any]:
        """The DataFrames `cosim.recording.read_run` gives for this run's recording, built
        from memory: the same topics, columns, dtypes, values (bit for bit) and attrs."""
        import pandas as pd

        s = self.signals
        n = s["q"].shape[1]
        out = {}
        for ch in channels_for(n, "v2_hat" in s, "q_m" in s):
            cols: dict[str, np.ndarray] = {"t": np.array(self.t, dtype=np.float64)}
            for name in ch.fields:
                block = np.asarray(s[name], dtype=np.float64)
                for i in range(block.shape[1]):
                    cols[f"{name}[{i + 1}]"] = block[:, i].copy()
            df = pd.DataFrame(cols)
            df.attrs = {"topic": ch.topic, "description": ch.description,
                        "units": dict(sorted(ch.units.items()))}
            out[ch.topic] = df
        return out


def channels_for(n: int, has_observer: bool, has_measured: bool = False):
    from cosim.recording import Channel

    chans = [
        Channel("/joint_state", {"q": n, "dq": n}, "measured joint state",
                {"q": "rad", "dq": "rad/s"}),
        Channel("/reference", {"q_d": n, "dq_d": n, "ddq_d": n}, "joint reference",
                {"q_d": "rad", "dq_d": "rad/s", "ddq_d": "rad/s^2"}),
        Channel("/control", {"tau": n, "s": n, "a_cmd": n},
                "torque held over the step, sliding variable, commanded nominal acceleration",
                {"tau": "N m", "a_cmd": "rad/s^2"}),
        Channel("/uncertainty", {"delta": n, "ddq": n},
                "true lumped uncertainty delta = ddq - (Z u + A) and the true acceleration",
                {"delta": "rad/s^2", "ddq": "rad/s^2"}),
        Channel("/ee", {"x": 3, "x_d": 3}, "tool-point position and its reference",
                {"x": "m", "x_d": "m"}),
    ]
    if has_observer:
        chans.insert(3, Channel("/observer", {"v2_hat": n, "delta_hat": n},
                                "FxDO estimates used for the torque at t",
                                {"v2_hat": "rad/s", "delta_hat": "rad/s^2"}))
    if has_measured:  # an implementation effect on (cosim.sensor): only then
        chans.append(Channel("/measured", {"q_m": n, "dq_m": n},
                             "the joint state the law stepped on (noise, encoder)",
                             {"q_m": "rad", "dq_m": "rad/s"}))
    return chans


def _ee_positions(model: pin.Model, q: np.ndarray) -> np.ndarray:
    """The tool frame's position at each row of q: the joints' placements, then that one
    frame's (what framesForwardKinematics computes for it, without the other frames)."""
    data = model.createData()
    fid = model.getFrameId("ee")
    out = np.empty((q.shape[0], 3))
    fk, frame = pin.forwardKinematics, pin.updateFramePlacement
    for k, qk in enumerate(q):
        fk(model, data, qk)
        out[k] = frame(model, data, fid).translation
    return out


def make_plant(scenario: Scenario, urdf_path: Path, disturbance, gravity_mps2: float):
    """The scenario's plant on the URDF, with the robot's gravity (m/s^2)."""
    if scenario.plant == "pybullet":
        from plant.pybullet_plant import PyBulletPlant

        return PyBulletPlant(urdf_path, disturbance=disturbance, gravity_mps2=gravity_mps2)
    from plant.reference_plant import ReferencePlant

    return ReferencePlant(urdf_path, disturbance=disturbance, gravity_mps2=gravity_mps2)


def simulate(scenario: Scenario, *, controller=None, progress: bool | None = None,
             fmu_path: str | Path | None = None) -> RunResult:
    """Run the closed loop of `scenario` in memory.

    The controller is the scenario's: `via="python"` calls the CasADi step in process,
    `via="fmu"` drives the law's FMU (`fmu_path`, or one built into the cache). A
    `controller` given explicitly takes precedence.
    """
    robot = arm_for(scenario)
    n = robot.n_dof
    urdf_text = robot.urdf_text
    plant_urdf = plant_urdf_for(scenario, robot)  # a sampled robot's, else the same text
    params = law_params(scenario, n)
    ref = reference_for(scenario, robot)
    h, K = scenario.step_s, scenario.n_steps
    t = np.arange(K) * h
    q_d, dq_d, ddq_d = ref.sample(t)
    q0 = np.array(scenario.initial_position(ref.on_path_initial_state()), dtype=float)
    if q0.shape != (n,):
        raise ValueError(f"scenario q0_rad has {q0.shape[0]} entries; robot {scenario.robot} "
                         f"has {n} joints")
    dq0 = np.zeros(n) if scenario.dq0_rps is None else np.array(scenario.dq0_rps, dtype=float)
    if dq0.shape != (n,):
        raise ValueError(f"scenario dq0_rps has {dq0.shape[0]} entries; need {n}")
    if controller is None and scenario.via == "fmu":
        from cosim.master import FMUController, fmu_controller

        controller = (FMUController(fmu_path, params, h) if fmu_path is not None
                      else fmu_controller(scenario))
    elif controller is None:
        controller = PythonController(scenario.law, urdf_text, params, h,
                                      gravity_mps2=robot.gravity_mps2)
    if getattr(controller, "n", n) != n:
        controller.close()
        raise ValueError(f"the controller is for {controller.n} joints; the arm has {n}")
    has_observer = scenario.law == "FxNTSMC"
    chain = delay = None
    if scenario.effects_on:
        from cosim.sensor import MeasurementChain, TorqueDelay

        chain = MeasurementChain(n, h, noise_q=scenario.noise_q, noise_dq=scenario.noise_dq,
                                 seed=scenario.noise_seed,
                                 encoder_counts=scenario.encoder_counts)
        delay = TorqueDelay(scenario.delay_steps, n, len(controller.diag_names))
        q_ms, dq_ms = [], []

    # q_k, dq_k are the plant's copies (fresh each step): kept as they are and stacked at
    # the end; what the controller returns may be its own buffer: copied row by row
    qs, dqs = [], []
    taus, ddqs = np.empty((K, n)), np.empty((K, n))
    diags = np.empty((K, len(controller.diag_names)))
    status, reason = STATUS_COMPLETED, ""
    wall0 = time.perf_counter()
    bar = _progress(K, scenario, progress)
    # the bar moves every ~2000 substeps (every 200 steps of the paper's 10): a run of long
    # steps (cosim.scenario.MAX_SUBSTEPS each, ~60 ms) shows its progress too
    every = max(1, min(200, 2000 // scenario.substeps))
    with tempfile.TemporaryDirectory(prefix="fxsmc-") as tmp:
        urdf_path = Path(tmp) / "arm.urdf"
        urdf_path.write_text(plant_urdf, encoding="utf-8")
        plant = make_plant(scenario, urdf_path, disturbance_for(scenario, n),
                           robot.gravity_mps2)
        try:
            plant.reset(q0, dq0)
            if chain is None:
                controller.reset(q0, dq0)
            else:  # from its first measurement; the chain starts again for step 0
                controller.reset(*chain.measure(0, plant.q, plant.dq))
                chain.reset()
            k_done = 0
            isfinite = np.isfinite  # the ufunc's own .all(): np.all's wrapper costs more here
            finite = math.isfinite
            vmax_allowed = scenario.max_velocity_rps
            substeps, t_list = scenario.substeps, t.tolist()  # t_k as Python floats
            q_next, dq_next = plant.q, plant.dq  # copies: the state each step starts from
            for k, t_k, qd_k, dqd_k, ddqd_k in zip(range(K), t_list, q_d, dq_d, ddq_d,
                                                   strict=True):
                q, dq = q_next, dq_next
                if chain is None:
                    q_in, dq_in = q, dq
                else:
                    q_in, dq_in = chain.measure(k, q, dq)
                try:
                    tau, diag = controller.step(t_k, q_in, dq_in, qd_k, dqd_k, ddqd_k)
                except StepRefused as exc:  # an FMU's fmi2Discard / fmi2Error mid-run
                    status, reason = STATUS_DIVERGED, f"controller refused the step {exc}"
                    break
                # A finite sum means every entry is finite (NaN and inf propagate); only
                # otherwise the exact test (a sum of huge finite values may overflow). On
                # Python floats: numpy's reductions cost ten times more on 3-vectors.
                if not finite(sum(tau.tolist())) and not isfinite(tau).all():
                    status, reason = STATUS_DIVERGED, (
                        f"non-finite torque {tau.tolist()} at t = {t_k:.6g} s")
                    break
                if chain is not None:
                    tau, diag = delay.push(tau, diag)
                    q_ms.append(q_in)
                    dq_ms.append(dq_in)
                try:
                    plant.step(tau, h, substeps, accelerations="first")
                except (PlantInputError, FloatingPointError) as exc:
                    status, reason = STATUS_DIVERGED, f"plant failed at t = {t_k:.6g} s: {exc}"
                    break
                qs.append(q)
                dqs.append(dq)
                taus[k], diags[k], ddqs[k] = tau, diag, plant.last_ddq[0]
                k_done = k + 1
                q_next, dq_next = plant.q, plant.dq
                dq_list = dq_next.tolist()
                if not finite(sum(q_next.tolist()) + sum(dq_list)) and not (
                        isfinite(q_next).all() and isfinite(dq_next).all()):
                    status, reason = STATUS_DIVERGED, (
                        f"non-finite state at t = {t_k + h:.6g} s")
                    break
                vmax = max(map(abs, dq_list))
                if vmax > vmax_allowed:
                    status, reason = STATUS_DIVERGED, _velocity_reason(
                        vmax, plant, dq0, scenario.max_velocity_rps, t_k + h)
                    break
                if bar is not None and k % every == 0:
                    bar.update(min(every, K - bar.n))
            else:
                k_done = K
        finally:
            plant.close()
            controller.close()
            if bar is not None:
                bar.close()
    wall = time.perf_counter() - wall0

    sl = slice(0, k_done)
    qs, dqs = _rows(qs, n), _rows(dqs, n)
    names = list(controller.diag_names)
    idx = {nm: i for i, nm in enumerate(names)}

    def diag_block(base: str) -> np.ndarray:
        return diags[sl][:, [idx[f"{base}[{i + 1}]"] for i in range(n)]]

    model = load_pinocchio(urdf_text, robot.gravity_mps2)
    a_cmd = diag_block("a_cmd")
    signals = {
        "q": qs[sl], "dq": dqs[sl], "q_d": q_d[sl], "dq_d": dq_d[sl], "ddq_d": ddq_d[sl],
        "tau": taus[sl], "s": diag_block("s"), "a_cmd": a_cmd,
        "delta": ddqs[sl] - a_cmd, "ddq": ddqs[sl],
        "x": _ee_positions(model, qs[sl]), "x_d": _ee_positions(model, q_d[sl]),
    }
    if has_observer:
        signals["v2_hat"] = diag_block("v2_hat")
        signals["delta_hat"] = diag_block("delta_hat")
    if chain is not None:
        signals["q_m"], signals["dq_m"] = _rows(q_ms, n)[sl], _rows(dq_ms, n)[sl]
    return RunResult(scenario, status, reason, t[sl], signals, wall)


def _rows(rows: list, width: int) -> np.ndarray:
    """The (len(rows), width) float64 array of the rows."""
    return np.array(rows, dtype=np.float64).reshape(len(rows), width)


def _progress(total: int, scenario: Scenario, progress: bool | None):
    if progress is None:
        progress = sys.stderr.isatty()
    if not progress:
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit="step", unit_scale=True, file=sys.stderr, leave=False,
                desc=f"{scenario.law} {scenario.params} via {scenario.via}")


def run_metadata(scenario: Scenario, repo_dir: Path | None = None) -> dict[str, Any]:
    from cosim.recording import git_commit, package_versions

    repo = repo_dir or Path(__file__).resolve().parents[1]
    return {
        "scenario": scenario.to_dict(),
        "versions": package_versions(PROVENANCE_PACKAGES),
        "git_commit": git_commit(repo),
        "format": "fxsmc.run/1",
    }


# Which signals each channel records (the order of the messages at one time step).
RECORDED_GROUPS: dict[str, tuple[str, ...]] = {
    "/joint_state": ("q", "dq"), "/reference": ("q_d", "dq_d", "ddq_d"),
    "/control": ("tau", "s", "a_cmd"), "/uncertainty": ("delta", "ddq"),
    "/ee": ("x", "x_d"), "/observer": ("v2_hat", "delta_hat"),
}
# ... and with an implementation effect on (cosim.sensor), what the law stepped on
MEASURED_GROUP: dict[str, tuple[str, ...]] = {"/measured": ("q_m", "dq_m")}


def _velocity_reason(vmax: float, plant, dq0, bound: float, t: float) -> str:
    """Why a run stopped on |dq| > bound, truthfully: a plant that clamps the joint
    velocity (PyBullet) shows its cap, not the velocity the arm would have had; an initial
    velocity already past the bound is named."""
    cap = getattr(plant, "max_joint_velocity_rps", None)
    if cap is not None and vmax >= cap:
        text = (f"|dq| reached {cap:g} rad/s, the plant's cap on joint velocity (PyBullet "
                f"clamps it there; unclamped it is larger), past max_velocity_rps = "
                f"{bound:g} at t = {t:.6g} s")
    else:
        text = f"|dq| = {vmax:.4g} rad/s exceeds max_velocity_rps = {bound:g} at t = {t:.6g} s"
    v0 = float(np.max(np.abs(dq0))) if len(dq0) else 0.0
    if v0 > bound:
        text += f" (the initial |dq(0)| = {v0:.4g} rad/s is past it already)"
    return text


def write_run(result: RunResult, path: str | Path, *, host=None,
              encoding: str = "ros1") -> Path:
    """Record `result` to an MCAP file (atomically); the status goes into the metadata.

    encoding: "ros1" (ros1msg channels, the default: the same values as "json", bit for
    bit, written in a sixth of the time and read faster) or "json" (JSON-schema channels);
    Foxglove reads both."""
    from cosim.frames import record_robot, recorder_extras
    from cosim.recording import RunRecorder

    s = result.signals
    n = s["q"].shape[1]
    has_observer, has_measured = "v2_hat" in s, "q_m" in s
    meta = run_metadata(result.scenario)
    meta["status"] = result.status_record()
    groups = {topic: names for topic, names in RECORDED_GROUPS.items()
              if has_observer or topic != "/observer"}
    if has_measured:
        groups.update(MEASURED_GROUP)
    # the robot for Foxglove's 3-D panel: its URDF and link frames (cosim.frames)
    urdf_text = arm_for(result.scenario).urdf_text
    with RunRecorder(path, channels_for(n, has_observer, has_measured), meta, host=host,
                     encoding=encoding, **recorder_extras(urdf_text, encoding)) as rec:
        rec.write_rows(result.t, {topic: {nm: s[nm] for nm in names}
                                  for topic, names in groups.items()})
        record_robot(rec, urdf_text, result.t, s)
    return Path(path)


def run_scenario(scenario: Scenario, out: str | Path | None = None, *,
                 progress: bool | None = None, fmu_path: str | Path | None = None,
                 encoding: str = "ros1") -> RunResult:
    """Simulate `scenario` (via python or via the FMU) and record it to `out` if given."""
    result = simulate(scenario, progress=progress, fmu_path=fmu_path)
    if out is not None:
        write_run(result, out, encoding=encoding)
    return result

