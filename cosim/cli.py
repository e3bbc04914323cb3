"""The `fxsmc` command line.

Exit codes: 0 success; 2 rejected input (one message on stderr naming the option and the
rule, no traceback, nothing written); 3 a run that diverged (its log is still written).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

EXIT_OK = 0
EXIT_BAD_INPUT = 2
EXIT_DIVERGED = 3


class UsageError(Exception):
    """Bad input the user can fix; printed as one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # argparse's own errors: same format, same exit code
        self.print_usage(sys.stderr)
        print(f"fxsmc: error: {message}", file=sys.stderr)
        raise SystemExit(EXIT_BAD_INPUT)


def _cmd_urdf(args: argparse.Namespace) -> int:
    from plant.robot import TABLE2_ARM
    from plant.urdf import write_urdf_file

    out = Path(args.out)
    if out.exists() and out.is_dir():
        raise UsageError(f"--out {out} is a directory; give a file path such as {out}/arm3.urdf")
    write_urdf_file(TABLE2_ARM, out)
    print(f"wrote {out} ({TABLE2_ARM.n_dof}-DOF arm '{TABLE2_ARM.name}', Table 2 of the paper)")
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="fxsmc",
        description="Reproduce the FxNTSMC + FxDO paper: robot model, runs, FMUs, metrics.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    p = sub.add_parser("urdf", help="write the Table 2 arm as a URDF file",
                       description="Write the paper's Table 2 arm as a URDF (deterministic text).")
    p.add_argument("--out", required=True, metavar="PATH", help="URDF file to write")
    p.set_defaults(func=_cmd_urdf)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except UsageError as exc:
        print(f"fxsmc {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"fxsmc {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
