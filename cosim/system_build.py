"""The system of one Scenario: Reference.fmu -> law FMU <-> Plant.fmu (<-> Sensor.fmu between
law and plant when an effect is on), with its parameters.

    spec = scenario_spec(scenario, law_fmu, plant_fmu, reference_fmu)
    ssp, fmu = build_system(scenario, "out/")      # out/<Law>.ssp, out/<Law>-system.fmu

Components "reference", "law", "plant" (the names cosim.system_run.CHANNELS reads).
Connections, one per joint i, in the order the system FMU applies them (a component's
inputs before its outputs are read):

    reference.q_d[i], dq_d[i], ddq_d[i] -> law.q_d[i], dq_d[i], ddq_d[i]
    plant.q[i], dq[i]                   -> law.q[i], dq[i]
    law.tau[i]                          -> plant.tau[i]

With an implementation effect on (`Scenario.effects_on`: a delay, noise or an encoder,
cosim.sensor), a fourth component "sensor" (fmus/sensor_fmu.py) sits in the loop, and the
plant -> law and law -> plant connections become, in this order:

    plant.q[i], dq[i]                   -> sensor.q[i], dq[i]
    sensor.q_m[i], dq_m[i]              -> law.q[i], dq[i]
    law.tau[i]                          -> sensor.tau_in[i]
    sensor.tau_out[i]                   -> plant.tau[i]

with the sensor's parameters bound (sensor_parameters). With every effect off the system is
the three-component one: the same SSD and parameter set as before the effects existed
(the FMUs inside change only where their own code changed).

Exposed unconnected outputs (recorded): plant.ddq[i], plant.x[1..3], reference.x_d[1..3],
law.s[i], law.a_cmd[i], and law.v2_hat[i], law.delta_hat[i] where the law has them.

Parameter set: the law's parameters as cosim.loop.law_params makes them (named set,
overrides, the scenario's uncertainty scale s; FMU names, q -> q_exp); the plant's q0[i],
dq0[i] (the scenario's initial state), disturbance_scale and substeps; the reference's
ik_branch (an Integer indexing cosim.scenario.IK_BRANCHES) and its
q0[i], the p(0) that "nearest" is nearest to (the master's reference's initial_state_rad).
"""

from __future__ import annotations

import contextlib
import io
import shutil
import tempfile
from pathlib import Path

import numpy as np

from fmus.system.model import Component, SystemSpec, SystemSpecError, array_connections

FORMAT = "fxsmc.system/1"
WORK_PREFIX = ".fxsmc-system-"     # the build's working folder in the out folder
PLANT_FMU, REFERENCE_FMU, SENSOR_FMU = "Plant.fmu", "Reference.fmu", "Sensor.fmu"
SYSTEM_FMI_VERSIONS = (2,)

# Why a system is built of FMI 2.0 components only (checked against fmpy 0.3.32): SSP 1.0
# connectors are scalars (ssc:Real, ssc:Integer, ...; no Dimension), so an .ssp cannot name
# an FMI 3.0 array variable such as q or tau; fmpy's simulate_ssp instantiates every
# component that is not FMI 1.0 as FMI 2.0 (FMU2Slave). (fmpy's container_fmu binary does
# load FMI 3.0 components; a system FMU of them would need FMI 3.0 array variables of its
# own, which this module does not write.)
FMI3_SYSTEM_REASON = ("SSP 1.0 connectors are scalars and cannot name FMI 3.0 array "
                      "variables (q, tau, ... with a Dimension), and fmpy's simulate_ssp "
                      "runs components as FMI 1.0/2.0 only; a system is built of FMI 2.0 "
                      "FMUs (the FMI 3.0 FMUs themselves: `fxsmc fmu build --fmi-version 3`)")


def check_fmi_version(fmi_version) -> None:
    """SystemSpecError unless `fmi_version` is one a system can be built of (2)."""
    if fmi_version not in SYSTEM_FMI_VERSIONS:
        raise SystemSpecError(f"--fmi-version {fmi_version}: not for a system: "
                              f"{FMI3_SYSTEM_REASON}")


def initial_state(scenario) -> tuple[np.ndarray, np.ndarray]:
    """q(0), dq(0) (rad, rad/s) of the scenario, as cosim.loop.simulate forms them."""
    from cosim.parts import reference_for, robot_for

    robot = robot_for(scenario)
    n = robot.n_dof
    ref = reference_for(scenario, robot)
    q0 = np.array(scenario.initial_position(ref.on_path_initial_state()), dtype=float)
    dq0 = np.zeros(n) if scenario.dq0_rps is None else np.array(scenario.dq0_rps, float)
    if q0.shape != (n,) or dq0.shape != (n,):
        raise SystemSpecError(f"initial state: need {n} joint values, got q0 {q0.tolist()}, "
                              f"dq0 {dq0.tolist()}")
    return q0, dq0


def law_parameters(scenario, n: int) -> dict[str, float]:
    """{"law.<FMU parameter>": value} of the scenario's parameter set (theta order)."""
    from cosim.parts import law_params
    from fmus.spec import PARAMETER_RENAMES

    params = law_params(scenario, n)
    out = {}
    for name, value in zip(params.names(), params.to_vector(), strict=True):
        base, bracket, rest = name.partition("[")
        out["law." + PARAMETER_RENAMES.get(base, base) + bracket + rest] = float(value)
    return out


def _disturbance_and_circle(scenario, n: int, ref_vars) -> dict[str, float]:
    """The plant's f_r + tau_d coefficients and the reference's circle when the scenario
    departs from the components' start values (the paper's: bound only then, so that the
    paper case's parameter set stays as it was)."""
    from cosim.parts import circle_path, disturbance_for
    from cosim.scenario import CIRCLE_FIELDS, DISTURBANCE_SCALARS, DISTURBANCE_VECTORS

    out: dict[str, float] = {}
    own = [k for k in ("disturbance_model", *DISTURBANCE_VECTORS, *DISTURBANCE_SCALARS)
           if getattr(scenario, k) is not None]
    if own or scenario.robot != "arm3":
        d = disturbance_for(scenario, n)
        for name, values in (("coulomb", d.coulomb_nm), ("viscous", d.viscous_nms),
                             ("modulated", d.modulated_nms), ("cubic", d.cubic_nm)):
            out.update({f"plant.{name}[{i + 1}]": float(v) for i, v in enumerate(values)})
        out.update({"plant.omega_d": d.omega_rps, "plant.phase_d": d.phase_rad})
    if any(getattr(scenario, k) is not None for k in CIRCLE_FIELDS) and "circle_x0" in ref_vars:
        c = circle_path(scenario)
        out.update({"reference.circle_x0": c.x0_m, "reference.circle_x_rate": c.x_rate_mps,
                    "reference.circle_y0": c.y0_m, "reference.circle_y_amp": c.y_amp_m,
                    "reference.circle_z0": c.z0_m, "reference.circle_z_amp": c.z_amp_m,
                    "reference.circle_omega": c.omega_radps})
    return out


def sensor_parameters(scenario) -> dict[str, float | int] | None:
    """The Sensor FMU's parameters {name: value} for the scenario's measurement chain and
    delay (cosim.sensor), or None when every effect is off (`Scenario.effects_on`): then
    the system has no sensor: the same SSD and parameter set as before the effects existed."""
    from fmus.sensor_fmu import seed_parts

    # a delay beyond the Sensor.fmu's capacity is no Scenario (cosim.scenario.MAX_DELAY_STEPS)
    if not scenario.effects_on:
        return None
    # an FMI 2.0 Integer is 32-bit signed: the sensor's counts parameter cannot hold more
    if scenario.encoder_counts is not None and scenario.encoder_counts > 2**31 - 1:
        raise SystemSpecError(f"--encoder-counts {scenario.encoder_counts}: the FMI system's "
                              f"Sensor.fmu takes at most 2147483647 counts per revolution "
                              f"(an FMI Integer); fxsmc run takes any")
    hi, lo = seed_parts(int(scenario.noise_seed))
    return {"noise_q": float(scenario.noise_q), "noise_dq": float(scenario.noise_dq),
            "noise_seed_hi": hi, "noise_seed_lo": lo,
            "encoder_counts": int(scenario.encoder_counts or 0),
            "delay_steps": int(scenario.delay_steps)}


def scenario_spec(scenario, law_fmu, plant_fmu, reference_fmu,
                  sensor_fmu=None) -> SystemSpec:
    from fmpy import read_model_description

    from cosim.parts import reference_for, robot_for
    from cosim.scenario import IK_BRANCHES

    def variables(component: str, fmu) -> dict:
        try:
            md = read_model_description(str(fmu))
        except Exception as exc:  # fmpy raises zip, XML and its own errors alike
            raise SystemSpecError(f"component {component!r}: {fmu} is not a valid FMU: "
                                  f"{(str(exc).splitlines() or [type(exc).__name__])[0]}"
                                  ) from None
        if not str(md.fmiVersion).startswith("2"):
            raise SystemSpecError(f"component {component!r}: {fmu} is an FMI "
                                  f"{md.fmiVersion} FMU: {FMI3_SYSTEM_REASON}")
        return {v.name: v for v in md.modelVariables}

    n = robot_for(scenario).n_dof
    law_vars = set(variables("law", law_fmu))
    plant_vars = variables("plant", plant_fmu)
    ref_vars = variables("reference", reference_fmu)
    sensor = sensor_parameters(scenario)
    if sensor is not None and sensor_fmu is None:
        raise SystemSpecError("the scenario has measurement or delay effects: the system "
                              "needs a Sensor.fmu")
    if sensor is not None:
        variables("sensor", sensor_fmu)
    connections = []
    for base in ("q_d", "dq_d", "ddq_d"):
        connections += array_connections("reference", base, "law", base, n)
    if sensor is None:
        for base in ("q", "dq"):
            connections += array_connections("plant", base, "law", base, n)
        connections += array_connections("law", "tau", "plant", "tau", n)
    else:
        # plant -> sensor -> law -> sensor -> plant, in the order the schedule needs: the
        # measurement of t_k before the law's torque of t_k, that before the delayed one
        for base in ("q", "dq"):
            connections += array_connections("plant", base, "sensor", base, n)
        for base in ("q", "dq"):
            connections += array_connections("sensor", f"{base}_m", "law", base, n)
        connections += array_connections("law", "tau", "sensor", "tau_in", n)
        connections += array_connections("sensor", "tau_out", "plant", "tau", n)
    outputs = [f"plant.ddq[{i}]" for i in range(1, n + 1)]
    outputs += [f"plant.x[{i}]" for i in (1, 2, 3)] + [f"reference.x_d[{i}]" for i in (1, 2, 3)]
    for base in ("s", "a_cmd", "v2_hat", "delta_hat"):
        if f"{base}[1]" in law_vars:
            outputs += [f"law.{base}[{i}]" for i in range(1, n + 1)]
    q0, dq0 = initial_state(scenario)
    params: dict[str, object] = law_parameters(scenario, n)
    for i in range(n):
        params[f"plant.q0[{i + 1}]"] = float(q0[i])
        params[f"plant.dq0[{i + 1}]"] = float(dq0[i])
    params["plant.disturbance_scale"] = float(scenario.disturbance_scale)
    params.update(_disturbance_and_circle(scenario, n, ref_vars))
    params["plant.substeps"] = int(scenario.substeps)
    if "substeps" in plant_vars and plant_vars["substeps"].type == "Real":
        params["plant.substeps"] = float(scenario.substeps)
    # "nearest" is nearest to the reference's own p(0) (plant.trajectory.JointReference's
    # initial_state_rad, the paper's p(0) whatever the plant starts from): bind that, so the
    # reference FMU picks the branch the master's reference picks
    ref_q0 = getattr(reference_for(scenario, robot_for(scenario)), "initial_state_rad", None)
    if ref_q0 is not None and "q0[1]" in ref_vars:
        for i, v in enumerate(np.asarray(ref_q0, dtype=float)):
            params[f"reference.q0[{i + 1}]"] = float(v)
    if "ik_branch" in ref_vars:
        # its number (an Enumeration or Integer variable): bound as ssv:Integer, the one
        # form every SSP host applies (fmus.system.ssp.BINDING_TYPES)
        params["reference.ik_branch"] = IK_BRANCHES.index(scenario.ik_branch)
    components = [Component("reference", reference_fmu), Component("law", law_fmu),
                  Component("plant", plant_fmu)]
    if sensor is not None:
        params.update({f"sensor.{k}": v for k, v in sensor.items()})
        components.insert(2, Component("sensor", sensor_fmu))
    return SystemSpec(
        name=scenario.law,
        components=components,
        connections=connections, parameters=params, outputs=outputs,
        start_time_s=0.0, stop_time_s=float(scenario.duration_s), step_s=float(scenario.step_s),
        description=f"{scenario.law} ({scenario.params}, s = {scenario.uncertainty_scale:g}) "
                    f"closed loop: reference -> law <-> "
                    f"{'plant' if sensor is None else 'sensor <-> plant'} (fxsmc)")


def component_fmu(kind: str, out_dir: Path) -> Path:
    """DIR/Plant.fmu or DIR/Reference.fmu by `fxsmc fmu build --component KIND --out DIR`."""
    import argparse

    import fmus.cli

    parser = argparse.ArgumentParser(prog="fxsmc")
    fmus.cli.register(parser.add_subparsers(dest="command", required=True))
    err = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        try:
            args = parser.parse_args(["fmu", "build", "--component", kind,
                                      "--out", str(out_dir)])
            rc = args.func(args)
        except SystemExit as exc:           # argparse: no --component yet
            rc = exc.code
    path = out_dir / (PLANT_FMU if kind == "plant" else REFERENCE_FMU)
    if rc != 0 or not path.is_file():
        msg = err.getvalue().strip().splitlines()
        raise SystemSpecError(f"{path.name}: `fxsmc fmu build --component {kind}` failed"
                              + (f": {msg[-1]}" if msg else ""))
    return path


def sensor_component_fmu(scenario, out_dir: Path) -> Path:
    """DIR/Sensor.fmu for the scenario's arm, with room for its delay (at least the default
    capacity, so that every d up to it shares one FMU)."""
    from cosim.parts import arm_for
    from fmus.build import FMUBuildError, build_component_fmu
    from fmus.sensor_fmu import DEFAULT_DELAY_CAPACITY

    d = int(scenario.delay_steps)
    try:
        return build_component_fmu("sensor", arm_for(scenario).urdf_text,
                                   out_dir / SENSOR_FMU,
                                   delay_capacity=max(d, DEFAULT_DELAY_CAPACITY))
    except FMUBuildError as exc:
        raise SystemSpecError(f"{SENSOR_FMU}: {exc}") from None


def build_system(scenario, out_dir: str | Path, *, law_fmu=None, plant_fmu=None,
                 reference_fmu=None, check_steps: int = 20,
                 fmi_version: int = 2) -> tuple[Path, Path]:
    """Write out_dir/<Law>.ssp and out_dir/<Law>-system.fmu for `scenario`: on any error
    both or neither (the previous pair stays); after a crash between the two renames the
    pair is mixed, which pair_mismatch names, and this build, run again, replaces it and
    removes the interrupted build's leftovers (archive.leftovers).

    The component FMUs default to the law's cached FMU (cosim.master.fmu_for_scenario)
    and `fxsmc fmu build --component plant|reference`. The system FMU is checked against
    its components for `check_steps` steps before anything is put in place. fmi_version:
    the components' FMI version; only 2 (FMI3_SYSTEM_REASON says why), anything else is a
    SystemSpecError before anything is written."""
    check_fmi_version(fmi_version)
    sensor_parameters(scenario)     # a delay the sensor cannot hold: before any work
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise SystemSpecError(f"--out {out_dir}: is a file, not a directory")
    created = not out_dir.exists()
    out_dir.mkdir(parents=True, exist_ok=True)
    try:
        return _build(scenario, out_dir, law_fmu, plant_fmu, reference_fmu, check_steps)
    except BaseException:
        if created and not any(out_dir.iterdir()):
            out_dir.rmdir()
        raise


def _build(scenario, out_dir: Path, law_fmu, plant_fmu, reference_fmu,
           check_steps: int) -> tuple[Path, Path]:
    from cosim.master import fmu_for_scenario
    from fmus.system.archive import leftovers, replace_together
    from fmus.system.container import check_system_fmu, write_system_fmu
    from fmus.system.model import resolve
    from fmus.system.ssp import write_ssp

    names = [f"{scenario.law}.ssp", f"{scenario.law}-system.fmu"]
    # an interrupted build's leftovers (one build per folder at a time, as the workflow
    # runs them): the pair itself is replaced below
    for stale in leftovers(out_dir, names, WORK_PREFIX):
        if stale.is_dir():
            shutil.rmtree(stale)
        else:
            stale.unlink(missing_ok=True)
    with tempfile.TemporaryDirectory(prefix=WORK_PREFIX, dir=out_dir) as tmp:
        work = Path(tmp)
        law_fmu = Path(law_fmu) if law_fmu else fmu_for_scenario(scenario)
        plant_fmu = Path(plant_fmu) if plant_fmu else component_fmu("plant", work)
        reference_fmu = (Path(reference_fmu) if reference_fmu
                         else component_fmu("reference", work))
        sensor_fmu = (sensor_component_fmu(scenario, work)
                      if sensor_parameters(scenario) is not None else None)
        system = resolve(scenario_spec(scenario, law_fmu, plant_fmu, reference_fmu,
                                       sensor_fmu))
        meta = {"format": FORMAT, "scenario": scenario.to_dict(),
                "n_dof": sum(1 for p in system.spec.connections if p[1].startswith("law.q[")),
                "components": {c.name: c.fmu.name for c in system.components}}
        fmu = write_system_fmu(system, work / names[1], metadata=meta)
        # the .ssp records its system FMU, so that a mixed pair (a crash between the two
        # renames below) is told apart: pair_mismatch
        ssp = write_ssp(system, work / names[0], metadata={
            **meta, "system_fmu": {"file": fmu.name, "guid": _guid(fmu)}})
        if check_steps:
            check_system_fmu(fmu, system, steps=check_steps)
        final = out_dir / ssp.name, out_dir / fmu.name
        # both or none: a failed rename puts the previous pair (or no file) back
        replace_together([(ssp, final[0]), (fmu, final[1])])
    return final


def _guid(fmu: Path) -> str:
    from fmpy import read_model_description

    return read_model_description(str(fmu)).guid


def pair_mismatch(path: Path, meta: dict) -> str | None:
    """Why the .ssp or system FMU `path` (its fxsmc metadata `meta`) and the other file of
    its build beside it are not one build; None if they are, or the other file is not
    there, or the .ssp records no system FMU (built before the record)."""
    import json
    import zipfile

    from fmus.system.ssp import METADATA

    path = Path(path)
    try:
        if path.suffix == ".ssp":
            ssp, record = path, meta.get("system_fmu")
            fmu = path.with_name(record["file"]) if record else None
        else:
            ssp, fmu = path.with_name(f"{meta['scenario']['law']}.ssp"), path
            if not ssp.is_file():
                return None
            with zipfile.ZipFile(ssp) as zf:
                record = json.loads(zf.read(METADATA)).get("system_fmu")
            if record and record.get("file") != fmu.name:
                return None
        if not record or not fmu.is_file():
            return None
        guid = _guid(fmu)
    except Exception as exc:            # a broken other file: the pair is not one build
        return (f"{path.name}: the other file of its build beside it cannot be read "
                f"({(str(exc).splitlines() or [type(exc).__name__])[0]})")
    if guid != record["guid"]:
        return (f"{ssp.name} records the system FMU {record['guid']}, but {fmu.name} beside "
                f"it is {guid}: not one build (an interrupted `fxsmc system build`?); "
                f"build again")
    return None
