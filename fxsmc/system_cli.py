"""`fxsmc system build` and `fxsmc system run`, for the top-level command line to register.

    fxsmc system build --law FxNTSMC [--params paper] [--set beta=3] [--scale 0.2]
                       [--ic paper|on-path | --q0 A,B,C] [--ik-branch nearest]
                       [--delay-steps N] [--noise-q SIGMA] [--noise-dq SIGMA]
                       [--noise-seed K] [--encoder-counts N] [--substep SECONDS]
                       [--fmi-version 2] --out DIR
    fxsmc system run DIR/FxNTSMC.ssp --out RUN.mcap       # or DIR/FxNTSMC-system.fmu
    fxsmc system run DIR/FxNTSMC.ssp --schedule jacobi --out RUN.mcap   # fmpy's loop

    add_parser(subparsers)      # adds the `system` command (args.func = main)
    main(args)                  # runs the parsed command; returns the exit code

Exit codes as for the other commands: 0 success; 2 rejected input (one line on stderr naming
the element: an unknown law or set, a bad --set, an effect flag out of its range (the
scenario's rules, naming the flag), an .ssp with a missing FMU or a dangling connection,
--fmi-version 3 or an FMI 3.0 component FMU, with the reason) and nothing
written; 3 a run that failed or diverged under fmpy.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from fxsmc import effect_options
from fxsmc.usage import UsageError, _floats, parse_overrides, scenario_usage_error

EXIT_OK, EXIT_BAD_INPUT, EXIT_DIVERGED = 0, 2, 3


# The same one-line, exit-2 errors and number parsing as the rest of the command line.
_Usage = UsageError


def add_parser(subparsers) -> argparse.ArgumentParser:
    import controllers
    from cosim.scenario import IK_BRANCHES, PARAM_SETS
    from cosim.system_run import DEFAULT_SCHEDULE, SCHEDULES

    p = subparsers.add_parser(
        "system", help="the experiment as a standard FMI system (SSP, one system FMU)",
        description="Build the paper's closed loop (reference -> law <-> plant) as an SSP 1.0 "
                    "archive and as one FMI 2.0 FMU, or run either under fmpy's own master.")
    # the top-level CLI calls args.func(args): that is main(), which dispatches and turns
    # refusals into exit 2 itself
    p.set_defaults(func=main)
    actions = p.add_subparsers(dest="system_command", metavar="ACTION", parser_class=type(p))
    actions.required = True
    b = actions.add_parser(
        "build", help="write DIR/<LAW>.ssp and DIR/<LAW>-system.fmu",
        description="Write the scenario's system: DIR/<LAW>.ssp (SSP 1.0, FMUs under "
                    "resources/, the parameter set as .ssv, 0..T s with step h) and "
                    "DIR/<LAW>-system.fmu (the same system as one FMU). With a delay, "
                    "noise or an encoder, Sensor.fmu sits between plant and law.")
    b.add_argument("--law", required=True, choices=controllers.LAWS)
    b.add_argument("--params", default="paper", choices=PARAM_SETS)
    b.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="override one parameter of the set (repeatable)")
    b.add_argument("--scale", type=float, default=0.2, metavar="S",
                   help="uncertainty scale s (default 0.2)")
    b.add_argument("--ic", default="paper", choices=("paper", "on-path"))
    b.add_argument("--q0", metavar="A,B,C", help="initial joint positions in rad (over --ic)")
    b.add_argument("--ik-branch", default="nearest", choices=IK_BRANCHES)
    b.add_argument("--disturbance-scale", type=float, default=1.0, metavar="D")
    b.add_argument("--duration", type=float, default=20.0, metavar="T")
    b.add_argument("--step", type=float, default=1e-3, metavar="H")
    b.add_argument("--substeps", type=int, default=10, metavar="N")
    # the implementation effects, as `fxsmc run` takes them: with a delay, noise or an
    # encoder on, the system gets a Sensor.fmu between plant and law
    effect_options.add_arguments(b)
    b.add_argument("--plant-fmu", metavar="Plant.fmu",
                   help="use this plant FMU (default: `fxsmc fmu build --component plant`)")
    b.add_argument("--reference-fmu", metavar="Reference.fmu",
                   help="use this reference FMU (default: built like the plant)")
    b.add_argument("--fmi-version", type=int, choices=(2, 3), default=2,
                   help="FMI version of the component FMUs (default 2; 3 is refused with "
                        "the reason: SSP 1.0 has no array connectors for FMI 3.0's arrays)")
    b.add_argument("--out", required=True, metavar="DIR")
    b.set_defaults(system_func=_cmd_build)
    r = actions.add_parser(
        "run", help="simulate a system with fmpy's own master and record it to MCAP",
        description="Run SYSTEM.ssp (its FMUs with fmpy, the archive's own parameter set, "
                    "in the SSD's connection order; --schedule jacobi: fmpy's simulate_ssp) "
                    "or SYSTEM.fmu (fmpy's FMU simulation) and record the standard "
                    "channels, read by `fxsmc metrics` like any run.")
    r.add_argument("system", metavar="SYSTEM.ssp|SYSTEM.fmu")
    r.add_argument("--out", required=True, metavar="RUN.mcap")
    r.add_argument("--encoding", default="json", choices=("json", "ros1"))
    r.add_argument("--schedule", default=DEFAULT_SCHEDULE, choices=SCHEDULES,
                   help="for an .ssp: ordered (default) = the SSD's connection order with "
                        "fmpy's FMU classes, the system FMU's and fxsmc run's schedule; "
                        "jacobi = fmpy's simulate_ssp (every component steps with the "
                        "previous step's values: the torque one step late)")
    r.set_defaults(system_func=_cmd_run)
    return p


def scenario_from_args(args: argparse.Namespace):
    from controllers import ParameterError
    from cosim.parts import law_params, robot_for
    from cosim.scenario import Scenario, ScenarioError

    overrides = parse_overrides(args.set)
    kw = dict(law=args.law, params=args.params, param_overrides=overrides, ic=args.ic,
              ik_branch=args.ik_branch, uncertainty_scale=args.scale,
              disturbance_scale=args.disturbance_scale, duration_s=args.duration,
              step_s=args.step, substeps=args.substeps, plant="reference", via="fmu",
              **effect_options.scenario_fields(args))
    if args.q0 is not None:
        kw.update(ic="custom", q0_rad=tuple(_floats("--q0", args.q0, 3)))
    try:
        scenario = Scenario(**kw)
    except ScenarioError as exc:
        raise scenario_usage_error(exc) from None
    try:
        law_params(scenario, robot_for(scenario).n_dof)
    except ParameterError as exc:
        raise _Usage(f"--params/--set/--scale: {exc}") from None
    return scenario


def _check_out(out) -> None:
    from filerules import output_problem

    problem = output_problem("--out", out)
    if problem:
        raise _Usage(problem)


def _cmd_build(args: argparse.Namespace) -> int:
    from cosim.system_build import build_system, check_fmi_version
    from fmus.system.model import SystemSpecError

    try:
        check_fmi_version(args.fmi_version)
    except SystemSpecError as exc:
        raise _Usage(str(exc)) from None
    _check_out(args.out)
    scenario = scenario_from_args(args)
    from fxsmc.fmu_options import check_component_fmu

    for kind in ("plant", "reference"):  # a file of the kind named, before any build
        v = getattr(args, f"{kind}_fmu")
        if v is not None:
            check_component_fmu(f"--{kind}-fmu", v, kind)
    try:
        ssp, fmu = build_system(scenario, args.out, plant_fmu=args.plant_fmu,
                                reference_fmu=args.reference_fmu,
                                fmi_version=args.fmi_version)
    except SystemSpecError as exc:
        raise _Usage(str(exc)) from None
    from fxsmc.usage import scenario_summary

    what = scenario_summary(scenario, skip=("plant", "step_s"))  # the effects too
    print(f"wrote {ssp} and {fmu}: {scenario.law} ({what}), "
          f"{scenario.duration_s:g} s, step {scenario.step_s:g} s")
    return EXIT_OK


def _cmd_run(args: argparse.Namespace) -> int:
    from cosim.loop import write_run
    from cosim.scenario import Scenario, ScenarioError
    from cosim.system_build import pair_mismatch
    from cosim.system_run import (
        DEFAULT_SCHEDULE,
        SCHEDULE_OF_KIND,
        SystemRunError,
        run_result,
        run_system,
    )
    from fmus.system.model import SystemSpecError

    path, out = Path(args.system), Path(args.out)
    if out.is_dir():
        raise _Usage(f"--out {out} is a directory; give a file such as {out}/run.mcap")
    if out.suffix != ".mcap":
        raise _Usage(f"--out {out}: give a file name ending in .mcap")
    _check_out(out)
    if path.is_dir():
        raise _Usage(f"{path} is a directory; give the .ssp or the system .fmu in it")
    if not path.is_file():
        raise _Usage(f"{path}: no such file")
    if path.suffix not in (".ssp", ".fmu"):
        raise _Usage(f"{path}: expected a .ssp or a .fmu file")
    if path.suffix == ".fmu" and args.schedule != DEFAULT_SCHEDULE:
        raise _Usage(f"--schedule {args.schedule}: for an .ssp only; {path.name} runs the "
                     f"system FMU's own schedule ({DEFAULT_SCHEDULE})")
    try:
        # the file's structure and scenario first: bad input is exit 2 before any run
        meta = system_metadata(path) or {}
    except SystemSpecError as exc:
        raise _Usage(str(exc)) from None
    if meta.get("format") != "fxsmc.system/1":
        raise _Usage(f"{path}: no fxsmc scenario in it (resources/fxsmc-system.json); "
                     f"not built by `fxsmc system build`")
    try:
        scenario = Scenario.from_dict(meta["scenario"])
    except ScenarioError as exc:
        raise _Usage(f"{path}: resources/fxsmc-system.json: {exc}") from None
    mismatch = pair_mismatch(path, meta)
    if mismatch is not None:
        raise _Usage(mismatch)
    try:
        run = run_system(path, schedule=args.schedule)
    except SystemSpecError as exc:
        raise _Usage(str(exc)) from None
    except SystemRunError as exc:
        print(f"fxsmc system run: {exc}", file=sys.stderr)
        return EXIT_DIVERGED
    try:
        result = run_result(run, scenario, int(meta["n_dof"]))
    except SystemRunError as exc:
        raise _Usage(str(exc)) from None
    write_run(result, out, encoding=args.encoding)
    if not result.completed:
        print(f"fxsmc system run: {result.reason}; written to {out}", file=sys.stderr)
        return EXIT_DIVERGED
    print(f"wrote {out}: {path.name} under fmpy, schedule {SCHEDULE_OF_KIND[run.kind]}, "
          f"{run.t.shape[0]} rows to t = {run.t[-1]:g} s in {run.wall_s:.2f} s")
    return EXIT_OK


def system_metadata(path: Path) -> dict | None:
    """The fxsmc metadata of an .ssp (after checking the archive) or a system FMU."""
    import tempfile
    import zipfile

    from fmus.system.model import SystemSpecError
    from fmus.system.ssp import METADATA, read_ssp

    if path.suffix == ".ssp":
        with tempfile.TemporaryDirectory(prefix="fxsmc-ssp-") as tmp:
            return read_ssp(path, tmp)[1]
    try:
        with zipfile.ZipFile(path) as zf:
            if METADATA not in zf.namelist():
                return None
            import json

            return json.loads(zf.read(METADATA))
    except zipfile.BadZipFile:
        raise SystemSpecError(f"{path}: not an FMU (not a zip file)") from None


# -- workflow steps (workflows/rules/system.smk: one call each from workflows/scripts/) ----

def system_build_step(scenario_json: str, out_dir: str | Path, log: str | Path,
                      law_fmu: str | Path | None = None) -> None:
    """DIR/<Law>.ssp and DIR/<Law>-system.fmu of the scenario (its plant made the FMU's)."""
    import json
    import time
    from dataclasses import replace

    from cosim.scenario import Scenario
    from cosim.system_build import build_system
    from filerules import append_log

    scenario = replace(Scenario.from_dict(json.loads(scenario_json)), plant="reference",
                       via="fmu")
    t0 = time.perf_counter()
    ssp, fmu = build_system(scenario, out_dir, law_fmu=law_fmu)
    append_log(log, f"wrote {ssp} and {fmu} ({scenario.law}, {scenario.params}; law FMU "
                    f"{law_fmu or 'from the cache'}) in {time.perf_counter() - t0:.2f} s")


def system_run_step(system: str | Path, schedule: str, out: str | Path, log: str | Path,
                    encoding: str = "json") -> None:
    """`fxsmc system run SYSTEM --schedule S --out OUT`; a refusal or failure raises."""
    from filerules import append_log

    parser = argparse.ArgumentParser(prog="fxsmc")
    add_parser(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["system", "run", str(system), "--schedule", schedule,
                              "--out", str(out), "--encoding", encoding])
    rc = main(args)
    append_log(log, f"fxsmc system run {system} --schedule {schedule}: exit {rc} -> {out}")
    if rc == EXIT_BAD_INPUT:
        raise RuntimeError(f"fxsmc system run {system}: rejected (exit 2); see the log")


def same_series(a, b) -> str | None:
    """None when two RunResults have the same status, times and signals bit for bit (NaN
    equal to NaN), else the first difference in words: for a signal, its first element
    that differs (name[column], 1-based as the recordings name them; row and time) with
    both values."""
    import numpy as np

    if (a.status, a.reason) != (b.status, b.reason):
        return f"status {a.status!r} ({a.reason}) against {b.status!r} ({b.reason})"
    if a.t.shape != b.t.shape or not np.array_equal(a.t, b.t):
        return f"the times differ ({a.t.shape[0]} and {b.t.shape[0]} rows)"
    if sorted(a.signals) != sorted(b.signals):
        return f"the signals differ: {sorted(a.signals)} and {sorted(b.signals)}"
    for name in sorted(a.signals):
        x, y = a.signals[name], b.signals[name]
        if x.shape != y.shape or x.dtype != y.dtype:
            return f"{name} differs: shape {x.shape} {x.dtype} against {y.shape} {y.dtype}"
        if x.tobytes() != y.tobytes():
            # bit for bit: NaN equal to NaN of the same bits, -0.0 unlike 0.0
            u2, v2 = (np.ascontiguousarray(z.reshape(z.shape[0], -1)) for z in (x, y))
            bits = (u2.view(np.uint8) != v2.view(np.uint8)).reshape(*u2.shape, -1)
            row, col = np.argwhere(bits.any(axis=-1))[0]
            where = f"{name}[{col + 1}]" if x.ndim > 1 else name
            return (f"{where} differs first at row {row} (t = {a.t[row]:.6g} s): "
                    f"{u2[row, col].item()!r} against {v2[row, col].item()!r}")
    return None


def system_runs_step(ssp: str | Path, system_fmu: str | Path, outs: dict, metrics: dict,
                     same: str | Path, log: str | Path, encoding: str = "ros1") -> None:
    """The case's three runs under fmpy in one process (workflows/rules/system.smk): the
    .ssp in its connection order and in Jacobi fashion, each recorded (`outs`: schedule
    kind -> .mcap, "ssp" and "ssp-jacobi"), and the system FMU; each run's metrics from
    memory (`metrics`: "fmu", "ssp", "ssp-jacobi" -> JSON; the file `fxsmc metrics` of its
    recording gives, bit for bit). The system FMU steps its components in the .ssp's
    connection order, so its series equal ssp.mcap's: that is checked, and written to
    `same` instead of a second recording of the same series (`fxsmc system run` of the
    system FMU records it). When they differ, the step raises RuntimeError with the first
    difference (also in the log) before writing any output: the job fails, rather than
    leave a statement of a difference among its results, and a rerun redoes it."""
    import time

    from cosim.loop import write_run
    from cosim.scenario import Scenario
    from cosim.system_run import run_result, run_system
    from filerules import append_log, atomic_write_text
    from reports.metrics import write_result_metrics

    results = {}
    for via, path, schedule in (("ssp", ssp, "ordered"), ("ssp-jacobi", ssp, "jacobi"),
                                ("fmu", system_fmu, "ordered")):
        path = Path(path)
        meta = system_metadata(path) or {}
        t0 = time.perf_counter()
        run = run_system(path, schedule=schedule)
        results[via] = run_result(run, Scenario.from_dict(meta["scenario"]), int(meta["n_dof"]))
        append_log(log, f"{via}: {path.name} under fmpy, schedule {schedule}: "
                        f"{results[via].status}, {run.t.shape[0]} rows in "
                        f"{time.perf_counter() - t0:.2f} s")
    diff = same_series(results["fmu"], results["ssp"])
    if diff is not None:
        message = (f"{system_fmu} under fmpy.simulate_fmu and {ssp} in its connection order "
                   f"differ, which the system FMU's container must not: {diff} (nothing "
                   f"written; `fxsmc system run` records each)")
        append_log(log, f"FAILED: {message}")
        raise RuntimeError(message)
    for via, result in results.items():
        if via in outs:
            write_run(result, outs[via], encoding=encoding)
            append_log(log, f"{via} -> {outs[via]}")
        write_result_metrics(result, metrics[via], log)
    text = (f"{Path(system_fmu).name} under fmpy.simulate_fmu and {Path(ssp).name} in its "
            f"connection order: the same series, bit for bit (status, times and every "
            f"recorded signal); the recording is {Path(outs['ssp']).name}")
    atomic_write_text(same, text + "\n")
    append_log(log, text)


def main(args: argparse.Namespace) -> int:
    """Run the parsed `system` command; errors are one line on stderr."""
    try:
        return int(args.system_func(args))
    except _Usage as exc:
        print(f"fxsmc system {args.system_command}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT


def _standalone(argv: list[str] | None = None) -> int:
    """`python -m fxsmc.system_cli ...`: the `system` command without the top-level CLI."""
    parser = argparse.ArgumentParser(prog="fxsmc")
    sub = parser.add_subparsers(dest="command", required=True)
    add_parser(sub)
    return main(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(_standalone())
