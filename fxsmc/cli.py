"""The `fxsmc` command line.

Exit codes: 0 success; 2 rejected input (one message on stderr naming the option and the
rule, no traceback, nothing written); 3 a run that diverged (its log is still written).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import re
import sys
from pathlib import Path

import controllers  # controllers.LAWS: the registry, read when the parser is built
from controllers.params import PARAM_SETS
from cosim.scenario import IK_BRANCHES, PLANTS, VIAS, Scenario
from fxsmc import effect_options, run_options
from fxsmc.usage import (  # noqa: F401 (UsageError: also for callers)
    UsageError,
    _floats,
    check_out,
    parse_overrides,
    scenario_summary,
    scenario_usage_error,
    warnings_as_ours,
)

# `fxsmc run`'s defaults: the fields of Scenario (the paper's experiment), read, not restated.
_SCENARIO_DEFAULTS = {f.name: f.default for f in dataclasses.fields(Scenario)}

EXIT_OK = 0
EXIT_BAD_INPUT = 2
EXIT_DIVERGED = 3


class _Parser(argparse.ArgumentParser):
    """argparse with our exit code, and errors from the (sub)command they belong to.

    A subcommand's parser leaves the arguments it does not know to its parent, which would
    report them under the top-level usage (`fxsmc run --parms paper` -> "usage: fxsmc
    COMMAND ..."). Here every parser refuses them itself, with its own usage and the
    nearest option it does know."""

    # argparse takes a value for an option only if it looks like a negative number to it:
    # "-20" and "-0.5", not "-1e-3" nor "-2.2,-4.2,3.2" (those become "expected one
    # argument" and a usage block). Numbers with exponents and comma lists of numbers are
    # values here, so that a negative sigma or phase reaches the check that names it.
    _NUMBER = r"(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
    _NEGATIVE = re.compile(rf"^-{_NUMBER}(?:,\s*[-+]?{_NUMBER})*$")

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = self._NEGATIVE

    def parse_known_args(self, args=None, namespace=None):
        ns, extras = super().parse_known_args(args, namespace)
        if extras:
            self.error(f"unrecognized arguments: {' '.join(extras)}{self._suggest(extras)}")
        return ns, extras

    def _suggest(self, extras: list[str]) -> str:
        import difflib

        known = [o for a in self._actions for o in a.option_strings if o.startswith("--")]
        for word in extras:
            if word.startswith("--"):
                close = difflib.get_close_matches(word.partition("=")[0], known, n=1)
                if close:
                    return f" (did you mean {close[0]}?)"
        return ""

    def error(self, message: str):  # argparse's own errors: same format, same exit code
        self.print_usage(sys.stderr)
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        raise SystemExit(EXIT_BAD_INPUT)


def _cmd_urdf(args: argparse.Namespace) -> int:
    from plant.robot import TABLE2_ARM, generic_arm
    from plant.urdf import write_urdf_file

    out = Path(args.out)
    dof = 3 if args.dof is None else args.dof
    if not 1 <= dof <= 99:
        raise UsageError(f"--dof {dof}: must be 1 ... 99 (joints)")
    if out.exists() and out.is_dir():
        raise UsageError(f"--out {out} is a directory; give a file path such as "
                         f"{out}/arm{dof}.urdf")
    check_out("--out", out)
    arm = TABLE2_ARM if dof == 3 else generic_arm(dof)
    write_urdf_file(arm, out)
    what = ("Table 2 of the paper" if dof == 3 else
            "generated: plant.robot.generic_arm, the scenario's robot arm" + str(dof))
    print(f"wrote {out} ({arm.n_dof}-DOF arm '{arm.name}', {what})")
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="fxsmc",
        description="Reproduce the FxNTSMC + FxDO paper: robot model, runs, FMUs, metrics.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    p = sub.add_parser("urdf", help="write the Table 2 arm (or an N-joint arm) as a URDF file",
                       description="Write the paper's Table 2 arm, or with --dof N a "
                                   "generated N-joint arm, as a URDF (deterministic text).")
    p.add_argument("--out", required=True, metavar="PATH", help="URDF file to write")
    p.add_argument("--dof", type=int, metavar="N",
                   help="joints: 3 (default) is the Table 2 arm; any other N from 1 to 99 a "
                        "generated N-joint arm (plant.robot.generic_arm: 0.3 m links of "
                        "4 kg / (1 + 0.3 i), first joint about z, then y and x in turn)")
    p.set_defaults(func=_cmd_urdf)
    p = sub.add_parser(
        "run", help="simulate one closed-loop run and record it to MCAP",
        description="Simulate one closed-loop run (law + plant + reference + disturbance) and "
                    "record every signal to an MCAP file. Defaults: the paper's scenario.")
    # Every default is Scenario's own (one source: tests/test_architecture.py checks it).
    d = _SCENARIO_DEFAULTS
    p.add_argument("--law", default=d["law"], choices=controllers.LAWS)
    p.add_argument("--params", default=d["params"], choices=PARAM_SETS,
                   help="named parameter set (default: %(default)s; paper = Table 3, "
                        "beta = 2.5)")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="override one parameter of the set, e.g. --set beta=3 (repeatable)")
    p.add_argument("--ic", choices=("paper", "on-path"),
                   help="initial position: the paper's p(0) = (-1.6, -1, -0.5) rad (default "
                        "for the Table 2 arm), or on the reference path (default for another "
                        "--urdf arm)")
    p.add_argument("--q0", metavar="Q1,Q2,...",
                   help="initial joint positions in rad, one per joint (overrides --ic)")
    p.add_argument("--dq0", metavar="V1,V2,...",
                   help="initial joint velocities in rad/s, one per joint (default 0)")
    p.add_argument("--urdf", metavar="ARM.urdf",
                   help="the arm: a fixed-base serial arm of revolute joints with a link 'ee' "
                        "(default: the paper's Table 2 arm). Any other arm follows a "
                        "joint-space sine reference; with --via fmu, --fmu names its FMU "
                        "(`fxsmc fmu build --urdf`) or one is built into the cache")
    p.add_argument("--ik-branch", default=d["ik_branch"], choices=IK_BRANCHES,
                   help="IK branch of the Table 2 arm's circle: the one nearest p(0) at t = 0 "
                        "(default, the paper's case) or a named one")
    p.add_argument("--scale", type=float, default=d["uncertainty_scale"], metavar="S",
                   help="uncertainty scale s: nominal model = (1 - s) x true "
                        "(default %(default)g)")
    p.add_argument("--disturbance-scale", type=float, default=d["disturbance_scale"],
                   metavar="D",
                   help="factor on the paper's friction + external torque (default %(default)g)")
    p.add_argument("--duration", type=float, default=d["duration_s"], metavar="T",
                   help="seconds (%(default)g)")
    p.add_argument("--step", type=float, default=d["step_s"], metavar="H",
                   help="communication step in s (%(default)g)")
    p.add_argument("--substeps", type=int, default=d["substeps"], metavar="N",
                   help="plant steps per communication step (%(default)s)")
    p.add_argument("--plant", default=d["plant"], choices=PLANTS)
    p.add_argument("--via", default=d["via"], choices=VIAS,
                   help="fmu: the law's FMI 2.0 FMU through fmpy (default; built on first "
                        "use into results/fmus/cache); python: the CasADi step in process")
    p.add_argument("--fmu", metavar="LAW.fmu",
                   help="with --via fmu: use this FMU (from `fxsmc fmu build`) instead of the "
                        "cached one")
    p.add_argument("--out", required=True, metavar="RUN.mcap", help="MCAP file to write")
    p.add_argument("--encoding", default="ros1", choices=("json", "ros1"),
                   help="MCAP message encoding: ros1 (ros1msg, default: the same values as "
                        "json, bit for bit, smaller and faster to write and read) or json "
                        "(JSON-schema channels)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    run_options.add_arguments(p)
    effect_options.add_arguments(p)
    p.set_defaults(func=_cmd_run)

    p = sub.add_parser(
        "metrics", help="print a recording's Table 4 metrics as JSON",
        description="Compute Table 4's RMSE (over [2, 20] s), settling times, peak torque, "
                    "chattering and observer error from an MCAP recording; print one JSON "
                    "object.")
    p.add_argument("mcap", metavar="RUN.mcap")
    p.add_argument("--window", default="2,20", metavar="T0,T1",
                   help="RMSE window in s (default 2,20 as in Table 4)")
    p.set_defaults(func=_cmd_metrics)


    import fmus.cli
    import fxsmc.bench_cli
    import fxsmc.export_cli
    import fxsmc.monte_carlo_cli
    import fxsmc.system_cli

    fmus.cli.register(sub)
    fxsmc.system_cli.add_parser(sub)
    fxsmc.export_cli.add_parser(sub)
    fxsmc.bench_cli.add_parser(sub)
    fxsmc.monte_carlo_cli.add_parser(sub)
    return parser


def _arm_from_args(args: argparse.Namespace) -> dict:
    """The scenario's arm keys for --urdf: none for the Table 2 arm (also when the file is
    its URDF), else robot "urdf" with the text, checked as every plant and law will read it."""
    if args.urdf is None:
        return {}
    from controllers.nominal import NominalModelError, read_chain
    from plant._common import load_pinocchio
    from plant.robot import TABLE2_ARM
    from plant.urdf import write_urdf

    path = Path(args.urdf)
    if not path.is_file():
        raise UsageError(f"--urdf {path}: no such file")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeError) as exc:
        raise UsageError(f"--urdf {path}: cannot read it ({exc})") from None
    if text == write_urdf(TABLE2_ARM):
        return {}
    try:
        read_chain(text)
        model = load_pinocchio(text)
    except (NominalModelError, ValueError, RuntimeError) as exc:
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise UsageError(f"--urdf {path}: {msg}") from None
    if model.nq != model.nv:
        raise UsageError(f"--urdf {path}: continuous joints are not supported (revolute only)")
    if not model.existFrame("ee"):
        raise UsageError(f"--urdf {path}: no link named 'ee' (the tool point)")
    return {"robot": "urdf", "urdf_text": text, "reference": "joint-sine"}


def _scenario_from_args(args: argparse.Namespace):
    from controllers import ParameterError
    from cosim.parts import arm_for
    from cosim.scenario import Scenario, ScenarioError

    overrides = parse_overrides(args.set)
    arm = _arm_from_args(args)
    table2 = not arm
    n = 3 if table2 else arm_for(Scenario(**arm)).n_dof
    if not table2 and args.ic == "paper":
        raise UsageError(f"--ic paper: the paper's p(0) is for the 3-joint Table 2 arm; this "
                         f"arm has {n} joints: give --q0 or --ic on-path")
    if not table2 and args.ik_branch != "nearest":
        raise UsageError(f"--ik-branch {args.ik_branch}: only for the Table 2 arm's circle; "
                         f"{args.urdf} follows a joint-space sine")
    kw = dict(law=args.law, params=args.params, param_overrides=overrides,
              ic=args.ic or ("paper" if table2 else "on-path"), ik_branch=args.ik_branch,
              uncertainty_scale=args.scale, disturbance_scale=args.disturbance_scale,
              duration_s=args.duration, step_s=args.step, substeps=args.substeps,
              plant=args.plant, via=args.via, **arm)
    if args.q0 is not None:
        kw.update(ic="custom", q0_rad=tuple(_floats("--q0", args.q0, n)))
    if args.dq0 is not None:
        kw.update(dq0_rps=tuple(_floats("--dq0", args.dq0, n)))
    kw.update(run_options.scenario_fields(args, n))
    kw.update(effect_options.scenario_fields(args))
    try:
        scenario = Scenario(**kw)
    except ScenarioError as exc:
        raise scenario_usage_error(exc) from None
    run_options.check(scenario)
    try:
        from cosim.parts import law_params

        law_params(scenario, n)
    except ParameterError as exc:
        raise UsageError(f"--params/--set/--scale: {exc}") from None
    return scenario


def _cmd_run(args: argparse.Namespace) -> int:
    from cosim.loop import run_scenario

    out = Path(args.out)
    if out.is_dir():
        raise UsageError(f"--out {out} is a directory; give a file such as {out}/run.mcap")
    if out.suffix != ".mcap":
        raise UsageError(f"--out {out}: the file name must end in .mcap")
    check_out("--out", out)
    scenario = _scenario_from_args(args)
    if args.fmu is not None:
        if scenario.via != "fmu":
            raise UsageError("--fmu: only with --via fmu")
        from fxsmc.fmu_options import check_law_fmu

        check_law_fmu("--fmu", args.fmu, scenario)
    from fmus.spec import FMUSpecError

    try:
        result = run_scenario(scenario, out, progress=False if args.no_progress else None,
                              fmu_path=args.fmu, encoding=args.encoding)
    except FMUSpecError as exc:  # a law the FMUs cannot describe (a plug-in's unit, output)
        raise UsageError(f"--via fmu: {exc}") from None
    rate = scenario.duration_s / result.wall_s if result.wall_s > 0 else float("inf")
    what = scenario_summary(scenario)  # the set, its overrides, every other flag given
    if not result.completed:
        print(f"fxsmc run: {scenario.law} ({what}) diverged: {result.reason}; partial run "
              f"written to {out}", file=sys.stderr)
        return EXIT_DIVERGED
    print(f"wrote {out}: {scenario.law} ({what}), {scenario.n_steps} steps in "
          f"{result.wall_s:.2f} s ({rate:.3g}x real time)")
    return EXIT_OK


def _cmd_metrics(args: argparse.Namespace) -> int:
    import json

    from cosim.recording import RecordingError
    from reports.metrics import MetricsError, metrics_from_mcap

    window = _floats("--window", args.window, 2)
    if not window[0] < window[1]:
        raise UsageError(f"--window {args.window!r}: need T0 < T1")
    path = Path(args.mcap)
    if path.is_dir():
        raise UsageError(f"{path} is a directory; give a recording such as {path}/run.mcap")
    if not path.is_file():
        raise UsageError(f"{path}: no such file")
    try:
        m = metrics_from_mcap(path, (window[0], window[1]))
    except (RecordingError, MetricsError) as exc:
        raise UsageError(str(exc)) from None
    print(json.dumps(m, indent=2))
    return EXIT_OK


def main(argv: list[str] | None = None) -> int:
    import warnings

    parser = build_parser()
    args = parser.parse_args(argv)
    # the command as the user typed it: "fxsmc system build", not "fxsmc system"
    name = " ".join(["fxsmc", args.command, *(getattr(args, a) for a in
                                                ("system_command", "fmu_command")
                                                if getattr(args, a, None))])
    caught, show = warnings_as_ours(name)
    with caught:
        warnings.showwarning = show
        return _main(args, name)


def _main(args: argparse.Namespace, name: str) -> int:
    try:
        rc = int(args.func(args))
        sys.stdout.flush()  # a closed pipe shows here, not at exit where it cannot be caught
        return rc
    except UsageError as exc:
        print(f"{name}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"{name}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # the reader went away (`fxsmc metrics run.mcap | head`): not an error of ours; the
        # interpreter must not complain again when it flushes stdout at exit
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
