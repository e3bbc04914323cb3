"""`fxsmc fmu build` and `fxsmc fmu validate`, registered into the fxsmc command line.

    fxsmc fmu build --law FxNTSMC [--params paper] [--urdf arm.urdf] [--fmi-version 2|3]
                    --out DIR
    fxsmc fmu build --component plant|reference|sensor [--urdf arm.urdf] --out DIR
    fxsmc fmu validate DIR/FxNTSMC.fmu

Exit codes as for the other commands: 0 success (validate: no problem found), 2 rejected
input, a failed build or (validate) problems found. Errors are one line on stderr, no
traceback, and a failed build leaves no file behind.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import controllers  # controllers.LAWS: the registry, read when the parser is built
from controllers.params import PARAM_SETS

COMPONENTS = {"plant": "Plant", "reference": "Reference", "sensor": "Sensor"}  # -> file stem
EXIT_OK = 0
EXIT_FAIL = 2


def register(sub) -> None:
    """Add the `fmu` command (with `build` and `validate`) to the subparsers `sub`."""
    p = sub.add_parser(
        "fmu", help="build or validate the native FMI 2.0 / 3.0 FMUs of the control laws",
        description="Native FMI 2.0 or 3.0 co-simulation FMUs of the control laws, generated "
                    "from "
                    "their CasADi step functions and compiled with the system C compiler. "
                    "See fmus/README.md for the variables and the step convention.")
    actions = p.add_subparsers(dest="fmu_command", metavar="ACTION", parser_class=type(p))
    actions.required = True

    b = actions.add_parser(
        "build", help="build DIR/<LAW>.fmu, DIR/Plant.fmu, DIR/Reference.fmu or DIR/Sensor.fmu",
        description="Generate C from the CasADi functions of a law (--law), of the arm's "
                    "true dynamics with the paper's disturbance (--component plant) or of "
                    "the Section 4 reference (--component reference: the circle and its "
                    "closed-form IK on the Table 2 arm, joint sines on other arms) or of "
                    "the measurement chain and torque delay between plant and law "
                    "(--component sensor: noise, encoder, delay), wrap it in the FMI 2.0 or "
                    "3.0 glue, compile it ($CC or cc) and write DIR/<LAW>.fmu, "
                    "DIR/Plant.fmu, DIR/Reference.fmu or DIR/Sensor.fmu (binary for this "
                    "platform plus "
                    "sources/ for `fmpy compile` elsewhere).")
    what = b.add_mutually_exclusive_group(required=True)
    what.add_argument("--law", choices=controllers.LAWS)
    what.add_argument("--component", choices=tuple(COMPONENTS))
    b.add_argument("--params", default=None, choices=PARAM_SETS,
                   help="a law's parameter set for the start values (default: paper = "
                        "Table 3)")
    b.add_argument("--urdf", metavar="PATH",
                   help="URDF of a fixed-base serial arm of revolute joints (default: the "
                        "paper's Table 2 arm)")
    b.add_argument("--out", required=True, metavar="DIR", help="directory to write the FMU to")
    b.add_argument("--fmi-version", type=int, choices=(2, 3), default=2,
                   help="2: FMI 2.0, scalars q[1] .. (default); 3: FMI 3.0, per-joint arrays "
                        "q, tau, ... with a Dimension")
    # not options of a build: an FMU's gains are parameters its importer sets; said so
    # rather than "did you mean --out?"
    b.add_argument("--set", "--scale", nargs="?", action=_NotABuildOption,
                   help=argparse.SUPPRESS)
    b.set_defaults(func=_cmd_build)

    v = actions.add_parser(
        "validate", help="check an FMU (fmpy's validation plus run-time checks)",
        description="Run fmpy's validation and our checks (binary, no Python dependency, "
                    "a short run, FMU state round trips, bad input refused); print a "
                    "summary. Exit 0 if clean, 2 with the problems.")
    v.add_argument("fmu", metavar="FMU", help="the .fmu file")
    v.set_defaults(func=_cmd_validate)


class _NotABuildOption(argparse.Action):
    def __call__(self, parser, namespace, values, option_string=None):
        parser.error(f"{option_string}: fxsmc fmu build has no {option_string}: the FMU's "
                     "gains (and uncertainty_scale) are tunable parameters that the "
                     "importing tool sets at instantiation; --params picks their start "
                     "values (fmus/README.md, 'Parameters and their rules'); for one run: "
                     f"`fxsmc run {option_string}` or `fxsmc system build {option_string}`")


def _fail(action: str, message: str) -> int:
    print(f"fxsmc fmu {action}: error: {message}", file=sys.stderr)
    return EXIT_FAIL


def _cmd_build(args: argparse.Namespace) -> int:
    from controllers.nominal import NominalModelError
    from controllers.params import ParameterError
    from fmus.build import FMUBuildError, build_component_fmu, build_fmu
    from fmus.spec import FMUSpecError

    out_dir = Path(args.out)
    stem = args.law or COMPONENTS[args.component]
    if args.component and args.params is not None:
        return _fail("build", f"--params {args.params} is for --law; the {args.component} "
                              f"FMU's parameters are its own (see its modelDescription)")
    params = args.params or "paper"
    from filerules import output_problem

    if out_dir.exists() and not out_dir.is_dir():
        return _fail("build", f"--out {out_dir} is a file; give a directory (the FMU is "
                              f"written as {out_dir}/{stem}.fmu)")
    problem = output_problem("--out", out_dir)
    if problem:
        return _fail("build", problem)
    if args.urdf is None:
        from plant.robot import TABLE2_ARM
        from plant.urdf import write_urdf

        urdf_text, origin = write_urdf(TABLE2_ARM), "the Table 2 arm"
    else:
        urdf = Path(args.urdf)
        try:
            urdf_text, origin = urdf.read_text(encoding="utf-8"), str(urdf)
        except FileNotFoundError:
            return _fail("build", f"--urdf {urdf}: no such file")
        except (OSError, UnicodeDecodeError) as exc:
            return _fail("build", f"--urdf {urdf}: cannot read it ({exc})")
    target = out_dir / f"{stem}.fmu"
    try:
        if args.law:
            path = build_fmu(args.law, urdf_text, target, params=params,
                             fmi_version=args.fmi_version)
        else:
            path = build_component_fmu(args.component, urdf_text, target,
                                       fmi_version=args.fmi_version)
    except NominalModelError as exc:
        return _fail("build", f"--urdf {origin}: {exc}")
    except ParameterError as exc:
        return _fail("build", f"--params {params}: {exc}")
    except (FMUBuildError, FMUSpecError) as exc:
        return _fail("build", str(exc))
    except OSError as exc:
        return _fail("build", f"--out {out_dir}: {exc}")
    from fmpy import read_model_description

    md = read_model_description(str(path))
    counts = {c: sum(v.causality == c for v in md.modelVariables)
              for c in ("input", "output", "parameter")}
    what = f"{args.law} ({params})" if args.law else f"the {args.component}"
    print(f"wrote {path}: {what} for {origin}; {counts['input']} inputs, "
          f"{counts['output']} outputs, {counts['parameter']} parameters (FMI "
          f"{md.fmiVersion})")
    return EXIT_OK


def _cmd_validate(args: argparse.Namespace) -> int:
    from fmus.validate import check_fmu

    path = Path(args.fmu)
    if path.is_dir():
        return _fail("validate", f"{path} is a directory; give the .fmu file")
    if not path.is_file():
        return _fail("validate", f"{path}: no such file")
    report = check_fmu(path)
    print(report.text())
    return EXIT_OK if report.ok else EXIT_FAIL
