"""`fxsmc bench`: what one 20-second paper-case run costs, against the bare parts.

Measured in one process and one sitting, each figure the median of `repeats` runs:

    floor_s            PyBullet alone: the same 20 s at h/substeps with a constant torque,
                       substepping inside the engine (numSubSteps), nothing in Python between
                       internal steps: the physics engine's own cost
    fmu_step_us        the FMU's set/get/doStep per communication step, from Python with the
                       least around it (ctypes on preallocated buffers), and its total for 20 s
    plant_s            the plant as the loop drives it: PyBulletPlant.step with the paper's
                       disturbance at every substep, constant torque (no controller)
    record_s           write_run of one paper-case run, ros1 (the default; = record_ros1_s)
    record_json_write_s  the same as JSON, record_json_s: its JSON text alone
    run_fmu_s          the full run via the FMU, recorded (ros1; = run_fmu_ros1_s)
    run_fmu_json_s     the same recorded as JSON; run_fmu_norec_s: not recorded
    metrics_s          metrics_from_mcap of its ros1 recording in process (metrics_json_s:
                       of its JSON one): reading the file back and the metrics
    run_python_s       the full run via the in-process CasADi step, recorded
    run_python_norec_s the same without recording
    sweep_1core_s      the paper's studies of the default sweep (66 runs; or --sweep-studies
    sweep_2core_s      S,...) via Snakemake, FMU builds to report, --cores 1 and 2, in a
                       scratch directory; results_mb: its results/ (other studies: own keys);
                       sweep_runs: how many runs that is
    full_2core_s       `snakemake --cores 2` of the whole default config (every study, Monte
                       Carlo and FMI system included) from an empty directory, FMU builds
                       included; full_results_mb: all it wrote under results/ (--no-full)
    peak_rss_mb        peak resident memory of one run as its batch job does it (the FMU
                       file given, recorded in the default encoding, metrics from memory; a
                       fresh process)
    run_reference_s    the paper case (FxNTSMC) via the FMU on the RK4 reference plant in our
                       master, not recorded: what the system runs are compared with
    system_fmu_s       the same closed loop as one system FMU under fmpy.simulate_fmu
                       (Reference.fmu -> law FMU <-> Plant.fmu inside fmpy's container)
    system_ssp_s       the .ssp in its connection order with fmpy's FMU classes
    system_ssp_jacobi_s  the .ssp under fmpy's simulate_ssp (Jacobi), all three unrecorded,
                       each from the file (extraction and the parameter read-back included)
    mc_*               the Monte Carlo study: samples per hour on 1 and 2 cores, kB per
                       sample, a projection for 10,000 samples (fxsmc/bench_mc.py; --no-mc)
Ratios to the floor are printed; `--json PATH` writes everything for later comparison.
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from fxsmc.bench_steps import bench_step_cost  # noqa: F401 (re-exported)
from fxsmc.bench_sweep import (  # noqa: F401 (re-exported)
    check_studies,
    full_seconds,
    sweep_runs,
    sweep_seconds,
    timed_sweep,
)
from plant.trajectory import DEFAULT_SUBSTEPS, PAPER_DURATION_S, PAPER_STEP_S

REPO = Path(__file__).resolve().parents[1]


def _median(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def floor_seconds(duration_s: float = PAPER_DURATION_S, h: float = PAPER_STEP_S,
                  substeps: int = DEFAULT_SUBSTEPS) -> float:
    """One timed pass of PyBullet alone (the plant's setup, then engine-side substepping)."""
    from plant.native import import_pybullet
    pb = import_pybullet()
    from plant.pybullet_plant import PyBulletPlant
    from plant.robot import TABLE2_ARM
    from plant.trajectory import PAPER_INITIAL_STATE_RAD
    from plant.urdf import write_urdf_file

    with tempfile.TemporaryDirectory() as tmp:
        urdf = write_urdf_file(TABLE2_ARM, Path(tmp) / "arm3.urdf")
        plant = PyBulletPlant(urdf)
        plant.reset(PAPER_INITIAL_STATE_RAD, (0.0, 0.0, 0.0))
        c, body, joints = plant._cid, plant._body, plant._joints
        pb.setPhysicsEngineParameter(fixedTimeStep=h, numSubSteps=substeps, physicsClientId=c)
        tau = [10.0, 120.0, 40.0]
        steps = int(round(duration_s / h))
        t0 = time.perf_counter()
        for _ in range(steps):
            pb.setJointMotorControlArray(body, joints, pb.TORQUE_CONTROL, forces=tau,
                                         physicsClientId=c)
            pb.stepSimulation(physicsClientId=c)
        dt = time.perf_counter() - t0
        plant.close()
    return dt


def run_seconds(via: str, record: bool, repeats: int, encoding: str = "ros1",
                duration_s: float = PAPER_DURATION_S) -> float:
    from cosim.loop import simulate, write_run
    from cosim.scenario import Scenario

    scenario = Scenario(via=via, duration_s=duration_s)
    with tempfile.TemporaryDirectory() as tmp:
        def once():
            r = simulate(scenario, progress=False)
            if record:
                write_run(r, Path(tmp) / "run.mcap", encoding=encoding)
        once()  # warm: builds the FMU into the cache, imports, first-call costs
        return _median(once, repeats)


def plant_seconds(duration_s: float = PAPER_DURATION_S, h: float = PAPER_STEP_S,
                  substeps: int = DEFAULT_SUBSTEPS) -> float:
    """The plant as the closed loop drives it (PyBulletPlant.step with the paper's
    disturbance at every substep and the logged acceleration), with a constant torque."""
    from plant.disturbance import paper_disturbance
    from plant.pybullet_plant import PyBulletPlant
    from plant.robot import TABLE2_ARM
    from plant.trajectory import PAPER_INITIAL_STATE_RAD
    from plant.urdf import write_urdf_file

    with tempfile.TemporaryDirectory() as tmp:
        urdf = write_urdf_file(TABLE2_ARM, Path(tmp) / "arm3.urdf")
        with PyBulletPlant(urdf, disturbance=paper_disturbance()) as plant:
            plant.reset(PAPER_INITIAL_STATE_RAD, (0.0, 0.0, 0.0))
            tau = [10.0, 120.0, 40.0]
            t0 = time.perf_counter()
            for _ in range(int(round(duration_s / h))):
                plant.step(tau, h, substeps, accelerations="first")
            return time.perf_counter() - t0


def record_seconds(repeats: int,
                   duration_s: float = PAPER_DURATION_S) -> tuple[float, float, float]:
    """(writing one recorded paper-case run as JSON, of which: formatting its JSON payloads;
    writing it as ros1, the default)."""
    from cosim.loop import simulate, write_run
    from cosim.recording import RunRecorder
    from cosim.scenario import Scenario

    result = simulate(Scenario(duration_s=duration_s), progress=False)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "run.mcap"
        write = _median(lambda: write_run(result, path, encoding="json"), repeats)
        write_ros1 = _median(lambda: write_run(result, path, encoding="ros1"), repeats)

        def encode() -> None:
            # the payload text alone: the part of recording that JSON itself costs
            rec = RunRecorder(Path(tmp) / "enc.mcap", _channels(result), {}, host={})
            try:
                for topic, fields in _groups(result).items():
                    rec._encode_rows(topic, rec._slots[topic], result.t, fields)
            finally:
                rec.abort()
        fmt = _median(encode, repeats)
    return write, fmt, write_ros1


def _channels(result):
    from cosim.loop import channels_for

    return channels_for(result.signals["q"].shape[1], "v2_hat" in result.signals)


def _groups(result) -> dict:
    from cosim.loop import RECORDED_GROUPS

    s = result.signals
    return {topic: {nm: s[nm] for nm in names} for topic, names in RECORDED_GROUPS.items()
            if all(nm in s for nm in names)}


def metrics_seconds(repeats: int, duration_s: float = PAPER_DURATION_S) -> tuple[float, float]:
    """(`metrics_from_mcap` of one paper-case run recorded as ros1, the same as JSON; a run
    shorter than Table 4's window over its last 80 %, as the workflow does)."""
    from cosim.loop import simulate, write_run
    from cosim.scenario import Scenario
    from reports.metrics import TABLE4_WINDOW_S, metrics_from_mcap

    result = simulate(Scenario(duration_s=duration_s), progress=False)
    window = TABLE4_WINDOW_S if duration_s >= TABLE4_WINDOW_S[1] else (0.2 * duration_s,
                                                                       duration_s)
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        for encoding in ("ros1", "json"):
            path = write_run(result, Path(tmp) / f"{encoding}.mcap", encoding=encoding)
            metrics_from_mcap(path, window)  # warm: imports
            out.append(_median(lambda p=path: metrics_from_mcap(p, window), repeats))
    return out[0], out[1]


def peak_rss_mb(duration_s: float = PAPER_DURATION_S) -> float:
    """Peak resident memory (MB) of a fresh process doing one run as its batch job does:
    the law's FMU given as a file (built beforehand, as the workflow's FMU rule does; the
    job never builds it, so it never imports the FMU generator), recorded in the default
    encoding, its metrics from memory (fxsmc.workflow_steps.simulate_batch_step)."""
    from cosim.master import fmu_for_scenario
    from cosim.scenario import Scenario

    scenario = Scenario(via="fmu", duration_s=float(duration_s))
    fmu = str(fmu_for_scenario(scenario))
    run = {"scenario": scenario.to_dict(), "mcap": "r.mcap", "metrics": "metrics.json",
           "log": "log.txt"}
    code = ("import json, os, resource, tempfile\n"
            "from fxsmc.workflow_steps import simulate_batch_step\n"
            "os.chdir(tempfile.mkdtemp())\n"
            f"simulate_batch_step({json.dumps(json.dumps([run]))}, "
            f"fmus={{{scenario.law!r}: {fmu!r}}})\n"
            "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                       env=dict(os.environ, PYTHONPATH=str(REPO)))
    return int(r.stdout.strip().splitlines()[-1]) / 1024.0  # ru_maxrss is in KiB on Linux


def system_seconds(repeats: int, law: str = "FxNTSMC", log=print) -> dict[str, float]:
    """run_reference_s, system_fmu_s, system_ssp_s, system_ssp_jacobi_s (module docstring):
    the system is built once (not timed), each run is the median of `repeats`."""
    from cosim.loop import simulate
    from cosim.scenario import Scenario
    from cosim.system_build import build_system
    from cosim.system_run import run_ssp, run_ssp_ordered, run_system_fmu

    scenario = Scenario(law=law, plant="reference", via="fmu")
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        log(f"{law} as a system: building the .ssp and the system FMU ...")
        ssp, fmu = build_system(scenario, tmp)
        for key, fn in (("run_reference_s", lambda: simulate(scenario, progress=False)),
                        ("system_fmu_s", lambda: run_system_fmu(fmu)),
                        ("system_ssp_s", lambda: run_ssp_ordered(ssp)),
                        ("system_ssp_jacobi_s", lambda: run_ssp(ssp))):
            log(f"{key} ...")
            fn()  # warm: imports, extraction caches, first calls
            out[key] = _median(fn, repeats)
    return out


def system_table(res: dict) -> list[str]:
    """The system rows of `table`, with each run's cost relative to our master's."""
    keys = [("our master, reference plant (no recording)", "run_reference_s"),
            ("system FMU under fmpy", "system_fmu_s"),
            ("SSP, connection order (fmpy FMU2Slave)", "system_ssp_s"),
            ("SSP, fmpy simulate_ssp (Jacobi)", "system_ssp_jacobi_s")]
    if "run_reference_s" not in res:
        return []
    ref = res["run_reference_s"]
    lines = [f"{'20 s paper case, FxNTSMC':42s} {'seconds':>9s} {'x master':>9s}"]
    lines += [f"{label:42s} {res[key]:9.3f} {res[key] / ref:9.2f}" for label, key in keys
              if key in res]
    return lines


def run_bench(*, repeats: int = 3, sweep: bool = True, log=print,
              sweep_studies: list[str] | None = None, mc: bool = True,
              mc_samples: int | None = None, duration_s: float = PAPER_DURATION_S,
              full: bool = True, full_dir: str | None = None) -> dict:
    """Every figure of the module docstring. `log` gets a line when a stage starts, one
    when it ends (with its wall time), and during the sweeps one per finished job.
    `duration_s`: the simulated time of each single-run figure (20 s: the paper case; the
    tests time a short run); the keys keep their names. `full_dir`: the whole reproduction
    runs there and is kept (default: a scratch directory)."""
    from contextlib import contextmanager

    done = {"n": 0}

    @contextmanager
    def stage(what: str):
        log(f"{what} ...")
        t0 = time.perf_counter()
        yield
        done["n"] += 1
        log(f"  done in {time.perf_counter() - t0:.1f} s ({done['n']} stages)")

    out: dict = {"machine": {"platform": platform.platform(), "cpus": os.cpu_count(),
                             "python": platform.python_version()},
                 "date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                 "repeats": repeats, "duration_s": float(duration_s)}
    with stage("floor: PyBullet alone"):
        out["floor_s"] = _median(lambda: floor_seconds(duration_s), repeats)
    with stage("native controller cost (FMU set/get/doStep)"):
        costs = bench_step_cost("FxNTSMC", steps=max(2, int(round(duration_s / PAPER_STEP_S))))
    out["fmu_step_us"] = costs["fmu_calls"]
    out["fmu_20s_s"] = costs["fmu_calls"] * 20_000 * 1e-6
    out["python_step_us"] = costs["python_step"]
    with stage("the plant alone (disturbance at every substep)"):
        out["plant_s"] = _median(lambda: plant_seconds(duration_s), repeats)
    with stage("recording alone (ros1, JSON), and the JSON formatting"):
        out["record_json_write_s"], out["record_json_s"], out["record_s"] = record_seconds(
            repeats, duration_s)
        out["record_ros1_s"] = out["record_s"]
    with stage("metrics of one run from its recording (ros1, JSON)"):
        out["metrics_s"], out["metrics_json_s"] = metrics_seconds(repeats, duration_s)
    for via in ("fmu", "python"):
        for record in (True, False):
            key = f"run_{via}_s" if record else f"run_{via}_norec_s"
            with stage(f"full run via {via}{'' if record else ', no recording'}"):
                out[key] = run_seconds(via, record, repeats, duration_s=duration_s)
    out["run_fmu_ros1_s"] = out["run_fmu_s"]
    with stage("full run via fmu, recorded as JSON"):
        out["run_fmu_json_s"] = run_seconds("fmu", True, repeats, encoding="json",
                                            duration_s=duration_s)
    with stage("peak memory of one run"):
        out["peak_rss_mb"] = peak_rss_mb(duration_s)
    with stage("the FMI system (system FMU, .ssp) beside our master"):
        out.update(system_seconds(repeats, log=log))
    if sweep:
        what = ("the paper's studies of the default sweep" if not sweep_studies
                else f"the studies {', '.join(sweep_studies)} of the default sweep")
        for cores in (1, 2):
            with stage(f"{what} on {cores} core(s), from an empty directory to the report"):
                out[f"sweep_{cores}core_s"], out["results_mb"] = sweep_seconds(
                    cores, sweep_studies, log=log)
        out["sweep_subset"] = what + " (workflows/config.yaml), FMU builds to report"
        out["sweep_runs"] = sweep_runs(sweep_studies)
    if mc:  # the Monte Carlo study's samples per hour and disk per sample (fxsmc/bench_mc.py)
        from fxsmc.bench_mc import mc_bench

        with stage("the Monte Carlo study's samples on 1 and 2 cores"):
            out.update(mc_bench(mc_samples, log=log))
    if full:
        with stage("the whole default reproduction on 2 cores, from an empty directory"):
            out["full_2core_s"], out["full_results_mb"] = full_seconds(2, log=log,
                                                                        workdir=full_dir)
    return out


def table(res: dict) -> str:
    floor = res["floor_s"]
    rows = [("floor: PyBullet alone, 20 s at 0.1 ms", "floor_s"),
            ("the plant (disturbance every substep)", "plant_s"),
            ("FMU set/get/doStep x 20 000", "fmu_20s_s"),
            ("recording one run (write_run), ros1", "record_s"),
            ("recording one run as JSON", "record_json_write_s"),
            ("  of which JSON formatting", "record_json_s"),
            ("metrics of one run from its ros1 file", "metrics_s"),
            ("metrics of one run from its JSON file", "metrics_json_s"),
            ("run via FMU, recorded (ros1)", "run_fmu_s"),
            ("run via FMU, no recording", "run_fmu_norec_s"),
            ("run via FMU, recorded as JSON", "run_fmu_json_s"),
            ("run via python, recorded", "run_python_s"),
            ("run via python, no recording", "run_python_norec_s"),
            ("sweep, 1 core", "sweep_1core_s"),
            ("sweep, 2 cores", "sweep_2core_s")]
    lines = [f"{'what':42s} {'seconds':>9s} {'x floor':>9s}", "-" * 62]
    for label, key in rows:
        if key in res:
            lines.append(f"{label:42s} {res[key]:9.3f} {res[key] / floor:9.2f}")
    lines.append("-" * 62)
    if "run_fmu_s" in res:
        ratio = res["run_fmu_s"] / res["run_python_s"]
        lines.append(f"via FMU / via python (recorded): {ratio:.2f}")
        lines.append(f"recording adds: {res['run_fmu_s'] / res['run_fmu_norec_s'] - 1:.0%} "
                     f"(FMU, ros1), {res['run_fmu_json_s'] / res['run_fmu_norec_s'] - 1:.0%} "
                     "(FMU, JSON)")
        lines.append("real-time factor via FMU, recorded: "
                     f"{res.get('duration_s', 20.0) / res['run_fmu_s']:.1f}")
    if "sweep_2core_s" in res:
        lines.append(f"sweep 2 cores / 1 core: {res['sweep_2core_s'] / res['sweep_1core_s']:.2f}"
                     f" ({res['sweep_subset']}; results/ {res['results_mb']:.0f} MB)")
        if "sweep_runs" in res and "run_fmu_s" in res:
            lines.append("sweep on 2 cores / its runs alone (sweep_runs x run_fmu_s / 2): "
                         f"{res['sweep_2core_s'] / (res['sweep_runs'] * res['run_fmu_s'] / 2):.2f}"
                         f" ({res['sweep_runs']} runs)")
    if "full_2core_s" in res:
        lines.append(f"the whole default reproduction on 2 cores: {res['full_2core_s']:.0f} s, "
                     f"results/ {res['full_results_mb']:.0f} MB")
    lines.append(f"peak RSS of one run: {res['peak_rss_mb']:.0f} MB; FMU step "
                 f"{res['fmu_step_us']:.1f} us, python step {res['python_step_us']:.1f} us")
    lines += system_table(res)
    from fxsmc.bench_mc import mc_table

    lines += mc_table(res)
    return "\n".join(lines)


def main_bench(json_path: str | None, repeats: int, sweep: bool,
               sweep_studies: list[str] | None = None, mc: bool = True,
               mc_samples: int | None = None, full: bool = True,
               full_dir: str | None = None) -> int:
    if full_dir is not None:
        Path(full_dir).mkdir(parents=True, exist_ok=True)
    res = run_bench(repeats=repeats, sweep=sweep, log=lambda m: print(m, file=sys.stderr),
                    sweep_studies=sweep_studies, mc=mc, mc_samples=mc_samples, full=full,
                    full_dir=full_dir)
    print(table(res))
    if json_path:
        from filerules import atomic_write_text

        atomic_write_text(json_path, json.dumps(res, indent=1) + "\n")
        print(f"wrote {json_path}")
    return 0

