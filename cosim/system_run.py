"""Run a system (.ssp archive or system .fmu) under fmpy's own master, not ours.

    run = run_system("out/FxNTSMC.ssp")         # schedule "ordered"; or the system .fmu
    run = run_system("out/FxNTSMC.ssp", schedule="jacobi")     # fmpy's simulate_ssp
    run.t                   (K,) s, ends at the stop time
    run.values["law.tau[1]"]  (K,) one series per exposed variable "<component>.<variable>"
    sig = standard_signals(run, n=3)            # {"q": (K, 3), ..., "delta": (K, 3)}
    result = run_result(run, scenario)          # a cosim.loop.RunResult for write_run

.ssp with schedule="jacobi": fmpy.ssp.simulation.simulate_ssp. fmpy 0.3.32 applies no
binding of the file itself (only a parameter set passed to it), so the archive's own
parameter set is read (every
ParameterBinding, the root's taking precedence as SSP says) and passed; before the run,
each component is instantiated the way fmpy does it and every bound value is read back.
Its loop records, at the row it labels t, the outputs after fmi2DoStep(t, h), i.e. the
values at t + h, and stops one row short of the stop time in its labels: the rows are
relabelled t + h, and the stop time is given as T - h/2 so that the row count is exactly
(T - t0)/h whatever the rounding of its accumulated time. Its schedule is Jacobi: every
component steps with the connector values of the previous step (all 0.0 before the first
one, fmpy's initial value for every connector), then all connections are applied.

.ssp with schedule="ordered" (the default): the same archive (FMUs, parameter set,
connections, experiment) driven step by step with fmpy's FMU2Slave in the order the SSD lists its
connections, which is the system FMU's schedule (fmus/system/container.py) and our master's:
the bound values and then the connections are set in initialization mode (so the law's
initial state is formed from q(0)), and after every fmi2DoStep(t_k, h) of all components
the connections are applied in order (reference -> law, plant -> law, then law -> plant:
the torque read is the law's output for the new inputs). Rows t0 .. T as for the system FMU.
fmpy 0.3.32's simulate_ssp has no option for this and SSP 1.0 no element for a schedule.

system .fmu: fmpy.simulate_fmu with step and output interval h; the bound parameters are
the FMU's start values (read back after initialization before the run). Rows t0 .. T
(K + 1 rows, t0 included: the outputs after initialization).

Channel mapping of the recording (cosim.loop.channels_for), in CHANNELS: each signal of a
channel is the series of one component's array variable, "<component>.<base>[i]";
delta = ddq - a_cmd as in cosim.loop.simulate.
"""

from __future__ import annotations

import math
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

# signal -> (component, FMU variable base, width: "n" for per joint, else a number)
CHANNELS: dict[str, tuple[str, str, str | int]] = {
    "q": ("plant", "q", "n"), "dq": ("plant", "dq", "n"), "ddq": ("plant", "ddq", "n"),
    "x": ("plant", "x", 3),
    "q_d": ("reference", "q_d", "n"), "dq_d": ("reference", "dq_d", "n"),
    "ddq_d": ("reference", "ddq_d", "n"), "x_d": ("reference", "x_d", 3),
    "tau": ("law", "tau", "n"), "s": ("law", "s", "n"), "a_cmd": ("law", "a_cmd", "n"),
    "v2_hat": ("law", "v2_hat", "n"), "delta_hat": ("law", "delta_hat", "n"),
}
OPTIONAL = ("v2_hat", "delta_hat")    # the observer's: FxNTSMC only
# With Sensor.fmu (an effect on) recorded as cosim.loop.simulate does: tau the plant's (the
# sensor's tau_out), the law's diagnostics of that torque (d steps late), /measured
SENSOR_CHANNELS = {"tau": ("sensor", "tau_out", "n"), "q_m": ("sensor", "q_m", "n"),
                   "dq_m": ("sensor", "dq_m", "n")}
DELAYED = ("s", "a_cmd", "v2_hat", "delta_hat")


class SystemRunError(RuntimeError):
    """The system could not be run as the file says; the message names the element."""


@dataclass
class SystemRun:
    # "ssp-ordered" | "ssp-jacobi" | "fmu" (named as the workflow's via, where "ssp" is
    # the ordered .ssp run; a kind is not recorded in any file)
    kind: str
    path: Path
    t: np.ndarray                               # (K,) s
    values: dict[str, np.ndarray] = field(default_factory=dict)   # "comp.var" -> (K,)
    parameters: dict[str, object] = field(default_factory=dict)   # what was bound
    step_s: float = 0.0
    start_time_s: float = 0.0
    stop_time_s: float = 0.0
    metadata: dict | None = None
    wall_s: float = 0.0


SCHEDULES = ("ordered", "jacobi")     # .ssp: the connection order | fmpy's simulate_ssp
DEFAULT_SCHEDULE = "ordered"          # the experiment's: the system FMU's and our master's
SCHEDULE_OF_KIND = {"ssp-ordered": "ordered (the SSD's connection order)",
                    "ssp-jacobi": "jacobi (fmpy's simulate_ssp, the torque one step late)",
                    "fmu": "ordered (the system FMU's container)"}


def run_system(path: str | Path, *, schedule: str = DEFAULT_SCHEDULE, **kw) -> SystemRun:
    """The .ssp under `schedule` (SCHEDULES), or the system .fmu (its own schedule, the
    ordered one: another schedule is refused)."""
    path = Path(path)
    if schedule not in SCHEDULES:
        raise SystemRunError(f"schedule {schedule!r}: expected one of {', '.join(SCHEDULES)}")
    if path.suffix == ".ssp":
        return run_ssp(path, **kw) if schedule == "jacobi" else run_ssp_ordered(path, **kw)
    if path.suffix == ".fmu":
        if schedule != DEFAULT_SCHEDULE:    # the container's schedule is the only one
            raise SystemRunError(f"{path.name}: --schedule {schedule} is for an .ssp; a "
                                 f"system FMU runs its own (ordered) schedule")
        return run_system_fmu(path, **kw)
    raise SystemRunError(f"{path}: expected a .ssp or a .fmu file")


def _n_steps(start: float, stop: float, h: float, where: str) -> int:
    n = round((stop - start) / h)
    if n < 1 or not math.isclose(start + n * h, stop, rel_tol=1e-9, abs_tol=1e-12):
        raise SystemRunError(f"{where}: the experiment [{start:g}, {stop:g}] s is not a whole "
                             f"number of steps of {h:g} s")
    return n


def _fmpy_parameter_set(name: str, parameters: dict, system) -> object:
    from fmpy.ssp.ssd import Parameter, ParameterSet

    # the Python values, not their XML literals: fmpy 0.3.32's set_value converts by the
    # FMU variable's type with float(), int() and, for a Boolean, `value != 0.0`, which
    # is True for the literal "false"
    ps = ParameterSet(name=name)
    for p, value in parameters.items():
        ps.parameters.append(Parameter(name=p, type=system.variable(p).type, value=value))
    return ps


def _close(a, b) -> bool:
    if isinstance(b, float):
        return a == b or (a != a and b != b)
    return a == b


def readback_ssp(path: str | Path) -> dict[str, tuple[object, object]]:
    """{parameter: (bound value, value read back)} with fmpy's own SSP instantiation."""
    from fmpy.ssp.simulation import free_fmu, get_value, instantiate_fmu
    from fmpy.ssp.ssd import find_components, read_ssd

    from fmus.system.model import resolve
    from fmus.system.ssp import read_ssp

    path = Path(path)
    with tempfile.TemporaryDirectory(prefix="fxsmc-ssp-") as tmp:
        spec, _ = read_ssp(path, tmp)
        system = resolve(spec)
        ps = _fmpy_parameter_set(spec.name, spec.parameters, system)
        ssd = read_ssd(str(path))
        out = {}
        for comp in find_components(ssd.system):
            instantiate_fmu(comp, tmp, spec.start_time_s, spec.stop_time_s, ps)
            try:
                for p, value in spec.parameters.items():
                    c, var = p.split(".", 1)
                    if c == comp.name:
                        out[p] = (value, get_value(comp, var))
            finally:
                free_fmu(comp)
    return out


def run_ssp(path: str | Path, *, check_parameters: bool = True) -> SystemRun:
    """The .ssp under fmpy.ssp.simulation.simulate_ssp with the archive's parameter set."""
    from fmpy.ssp.simulation import simulate_ssp

    from fmus.system.model import resolve
    from fmus.system.ssp import read_ssp

    path = Path(path)
    with tempfile.TemporaryDirectory(prefix="fxsmc-ssp-") as tmp:
        spec, meta = read_ssp(path, tmp)
        system = resolve(spec)
    h, t0, t1 = spec.step_s, spec.start_time_s, spec.stop_time_s
    n = _n_steps(t0, t1, h, path.name)
    if check_parameters:
        for p, (bound, got) in readback_ssp(path).items():
            if not _close(got, bound):
                raise SystemRunError(f"{path.name}: parameter {p} = {bound!r} did not take "
                                     f"effect (reads {got!r})")
    ps = _fmpy_parameter_set(spec.name, spec.parameters, system)
    wall0 = time.perf_counter()
    try:
        rows = simulate_ssp(str(path), start_time=t0, stop_time=t1 - 0.5 * h, step_size=h,
                            parameter_set=ps)
    except Exception as exc:
        raise SystemRunError(f"{path.name}: fmpy's SSP simulation failed: {exc}") from None
    wall = time.perf_counter() - wall0
    if rows.shape[0] != n:
        raise SystemRunError(f"{path.name}: fmpy returned {rows.shape[0]} rows, expected {n}")
    parameter_connectors = {p for p in spec.parameters}
    values = {name: np.asarray(rows[name], dtype=float) for name in rows.dtype.names[1:]
              if name not in parameter_connectors}
    # the row fmpy labels t_k holds the values after the step from t_k: they are at t_{k+1}
    t = t0 + (np.arange(n) + 1.0) * h
    return SystemRun("ssp-jacobi", path, t, values, dict(spec.parameters), h, t0, t1, meta, wall)


def run_ssp_ordered(path: str | Path, *, check_parameters: bool = True) -> SystemRun:
    """The .ssp with fmpy's FMU2Slave in the SSD's connection order (module docstring)."""
    from fmus.system.instances import get_value, open_component, set_value
    from fmus.system.model import resolve
    from fmus.system.ssp import read_ssp

    path = Path(path)
    with tempfile.TemporaryDirectory(prefix="fxsmc-ssp-") as tmp:
        spec, meta = read_ssp(path, tmp)
        system = resolve(spec)
        h, t0, t1 = spec.step_s, spec.start_time_s, spec.stop_time_s
        n = _n_steps(t0, t1, h, path.name)
        parts = {c.name: open_component(c, Path(tmp) / "run" / c.name)[0]
                 for c in system.components}
        # consecutive connections between the same two components share one get and one set
        groups: list[tuple[str, str, list[int], list[int]]] = []
        for a, b in spec.connections:
            (ca, _), (cb, _) = a.split(".", 1), b.split(".", 1)
            if not groups or groups[-1][:2] != (ca, cb):
                groups.append((ca, cb, [], []))
            groups[-1][2].append(system.variable(a).valueReference)
            groups[-1][3].append(system.variable(b).valueReference)
        wired = [(parts[ca], va, parts[cb], vb) for ca, cb, va, vb in groups]
        exposed = [a for a, _ in spec.connections] + [o for o in spec.outputs
                                                      if o not in {a for a, _ in spec.connections}]
        reads = [(parts[c.name], [system.variable(p).valueReference for p in names], names)
                 for c in system.components
                 if (names := [p for p in exposed if p.split(".", 1)[0] == c.name])]
        rows = np.empty((n + 1, len(exposed)))
        col = {p: i for i, p in enumerate(p for _, _, names in reads for p in names)}

        def propagate():
            for src, vs, dst, vd in wired:
                dst.setReal(vd, src.getReal(vs))

        wall0 = time.perf_counter()
        live = []
        try:
            for f in parts.values():
                f.instantiate()
                live.append(f)
                f.setupExperiment(startTime=t0)
            for p, value in spec.parameters.items():
                set_value(parts[p.split(".", 1)[0]], system.variable(p), value)
            for f in parts.values():
                f.enterInitializationMode()
            propagate()
            for f in parts.values():
                f.exitInitializationMode()
            if check_parameters:
                for p, bound in spec.parameters.items():
                    got = get_value(parts[p.split(".", 1)[0]], system.variable(p))
                    if not _close(got, bound):
                        raise SystemRunError(f"{path.name}: parameter {p} = {bound!r} did not "
                                             f"take effect (reads {got!r})")
            for k in range(n + 1):
                j = 0
                for f, vrs, _ in reads:
                    rows[k, j:j + len(vrs)] = f.getReal(vrs)
                    j += len(vrs)
                if k == n:
                    break
                t = t0 + k * h          # the container's and our master's t_k (no sums)
                for f in parts.values():
                    f.doStep(currentCommunicationPoint=t, communicationStepSize=h)
                propagate()
        except SystemRunError:
            raise
        except Exception as exc:    # fmpy raises FMICallException with the FMU's status
            raise SystemRunError(f"{path.name}: the ordered run failed: {exc}") from None
        finally:
            for f in live:
                try:
                    f.terminate()
                finally:
                    f.freeInstance()
        wall = time.perf_counter() - wall0
    t = t0 + np.arange(n + 1) * h
    values = {p: rows[:, col[p]].copy() for p in exposed}
    return SystemRun("ssp-ordered", path, t, values, dict(spec.parameters), h, t0, t1, meta,
                     wall)


def _container_metadata(path: Path) -> dict | None:
    import json
    import zipfile

    from fmus.system.ssp import METADATA

    with zipfile.ZipFile(path) as zf:
        return json.loads(zf.read(METADATA)) if METADATA in zf.namelist() else None


def readback_system_fmu(path: str | Path) -> dict[str, tuple[object, object]]:
    """{parameter: (start value, value read back through the system FMU after init)}."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    path = Path(path)
    md = read_model_description(str(path))
    bound = [v for v in md.modelVariables if v.causality in ("parameter", "input")]
    d = extract(str(path))
    try:
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=d,
                        modelIdentifier=md.coSimulation.modelIdentifier, instanceName="check")
        fmu.instantiate()
        fmu.setupExperiment(startTime=float(md.defaultExperiment.startTime or 0.0))
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        out = {}
        for v in bound:
            if v.type == "Real":
                out[v.name] = (float(v.start), fmu.getReal([v.valueReference])[0])
            elif v.type in ("Integer", "Enumeration"):
                out[v.name] = (int(v.start), fmu.getInteger([v.valueReference])[0])
        fmu.terminate()
        fmu.freeInstance()
    finally:
        shutil.rmtree(d, ignore_errors=True)
    return out


def run_system_fmu(path: str | Path, *, check_parameters: bool = True) -> SystemRun:
    """The system FMU under fmpy.simulate_fmu, its DefaultExperiment, step = interval = h."""
    from fmpy import read_model_description, simulate_fmu

    path = Path(path)
    if not path.is_file():
        raise SystemRunError(f"{path}: no such file")
    try:
        md = read_model_description(str(path), validate=True)
    except Exception as exc:
        raise SystemRunError(f"{path}: not a valid FMU: {str(exc).splitlines()[0]}") from None
    de = md.defaultExperiment
    if de is None or de.stepSize is None or de.stopTime is None:
        raise SystemRunError(f"{path.name}: no DefaultExperiment with stopTime and stepSize")
    h, t0, t1 = float(de.stepSize), float(de.startTime or 0.0), float(de.stopTime)
    n = _n_steps(t0, t1, h, path.name)
    parameters = {}
    if check_parameters:
        for p, (bound, got) in readback_system_fmu(path).items():
            if not _close(got, bound):
                raise SystemRunError(f"{path.name}: parameter {p} = {bound!r} did not take "
                                     f"effect (reads {got!r})")
            parameters[p] = bound
    outputs = [v.name for v in md.modelVariables if v.causality == "output"]
    wall0 = time.perf_counter()
    try:
        rows = simulate_fmu(str(path), start_time=t0, stop_time=t1, step_size=h,
                            output_interval=h, output=outputs, fmi_type="CoSimulation")
    except Exception as exc:
        raise SystemRunError(f"{path.name}: fmpy's simulation failed: {exc}") from None
    wall = time.perf_counter() - wall0
    t = np.asarray(rows["time"], dtype=float)
    if t.shape[0] != n + 1 or not math.isclose(t[-1], t1, rel_tol=1e-12):
        raise SystemRunError(f"{path.name}: the run ended at t = {t[-1]!r} s after "
                             f"{t.shape[0]} rows; expected {n + 1} rows to {t1!r} s")
    values = {name: np.asarray(rows[name], dtype=float) for name in outputs}
    return SystemRun("fmu", path, t, values, parameters, h, t0, t1, _container_metadata(path),
                     wall)


def standard_signals(run: SystemRun, n: int, *,
                     channels: dict[str, tuple[str, str, str | int]] | None = None,
                     delay_steps: int = 0) -> dict[str, np.ndarray]:
    """The recording's signals {name: (K, width)} from the run's series, by `channels`
    (default CHANNELS, with SENSOR_CHANNELS when the system has a sensor); the observer's
    are left out if the law has none. With a sensor, the law's diagnostics (DELAYED) are
    shifted by `delay_steps` rows (zeros first), to be those of the torque applied."""
    sensor = channels is None and "sensor.q_m[1]" in run.values
    channels = CHANNELS if channels is None else channels
    if sensor:
        channels = {**channels, **SENSOR_CHANNELS}
    out: dict[str, np.ndarray] = {}
    for sig, (comp, base, width) in channels.items():
        w = n if width == "n" else int(width)
        names = [f"{comp}.{base}[{i}]" for i in range(1, w + 1)]
        missing = [x for x in names if x not in run.values]
        if missing:
            if sig in OPTIONAL and len(missing) == w:
                continue
            raise SystemRunError(f"{run.path.name}: signal {sig!r} needs {missing[0]}, which "
                                 f"the system does not expose")
        out[sig] = np.column_stack([run.values[x] for x in names])
    for sig in [x for x in DELAYED if x in out] if sensor and delay_steps else ():
        late = np.zeros_like(out[sig])     # zeros until the law's first output arrives
        late[delay_steps:] = out[sig][:max(out[sig].shape[0] - delay_steps, 0)]
        out[sig] = late
    out["delta"] = out["ddq"] - out["a_cmd"]
    return out


def run_result(run: SystemRun, scenario, n: int):
    """A cosim.loop.RunResult of the run (completed if every value is finite)."""
    from cosim.loop import STATUS_COMPLETED, STATUS_DIVERGED, RunResult

    signals = standard_signals(run, n, delay_steps=int(scenario.delay_steps))
    bad = [k for k, v in signals.items() if not np.isfinite(v).all()]
    status = STATUS_DIVERGED if bad else STATUS_COMPLETED
    reason = f"non-finite {bad[0]}" if bad else ""
    return RunResult(scenario, status, reason, run.t, signals, run.wall_s)
