"""The implementation effects as flags (issue 23): `fxsmc run` and `fxsmc system build` take
the same ones, parsed and checked here (Scenario fields of the same meaning,
`cosim.scenario.EFFECT_DEFAULTS`; the chain in cosim/sensor.py). All off by default: a run
without them is the run it was.

    --substep SECONDS      the plant's substep held at it: substeps = step / substep, which
                           must be an integer (then --substeps may be left out)
    --delay-steps N        the torque applied over [t_k, t_k+1] is computed from the
                           measurement of t_{k-N} (zeros before the first one arrives)
    --noise-q SIGMA        rad, white Gaussian noise on the measured q
    --noise-dq SIGMA       rad/s, on the measured dq
    --noise-seed K         the noise's seed, 0 <= K < 2^63
    --encoder-counts N     q quantised to 2 pi / N rad, dq its backward difference over h

A command adds them with `add_arguments(parser)` and reads them with
`scenario_fields(args)` ({field: value} of the flags given), or `with_effects(scenario,
args)` (the scenario with them, checked): bad input is a UsageError of one line naming the
flag and the value.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import re

from fxsmc.usage import UsageError, scenario_usage_error

# flag -> (Scenario field, int or float, help)
FLAGS = {
    "--substep": ("substep_s", float, "the plant's substep in s, held while --step varies "
                  "(substeps = step / substep, an integer; default: --substeps)"),
    "--delay-steps": ("delay_steps", int, "measurement-to-torque delay in controller steps "
                      "(default 0)"),
    "--noise-q": ("noise_q", float, "sigma of white Gaussian noise on the measured q in rad "
                  "(default 0)"),
    "--noise-dq": ("noise_dq", float, "sigma of white Gaussian noise on the measured dq in "
                   "rad/s (default 0)"),
    "--noise-seed": ("noise_seed", int, "the noise generator's seed, 0 <= K < 2^63 "
                     "(default 0)"),
    "--encoder-counts": ("encoder_counts", int, "an encoder of N counts per revolution: q "
                         "quantised to 2 pi/N rad, dq its backward difference (default: none)"),
}
METAVARS = {"--substep": "SECONDS", "--delay-steps": "N", "--noise-q": "SIGMA",
            "--noise-dq": "SIGMA", "--noise-seed": "K", "--encoder-counts": "N"}
_INT = re.compile(r"[+-]?\d+")


def _dest(flag: str) -> str:
    return flag[2:].replace("-", "_")


def add_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("implementation effects (default: off, the paper's ideal loop)")
    for flag, (_, _, text) in FLAGS.items():
        # read as text, so that a bad value is one line naming it (not argparse's usage)
        g.add_argument(flag, metavar=METAVARS[flag], help=text)


def _value(flag: str, text: str, kind: type):
    t = text.strip()
    if kind is int:
        if not _INT.fullmatch(t):
            raise UsageError(f"{flag} {text!r}: expected an integer")
        return int(t)
    try:
        v = float(t)
    except ValueError:
        raise UsageError(f"{flag} {text!r}: expected a number") from None
    if not math.isfinite(v):
        raise UsageError(f"{flag} {text!r}: must be finite")
    return v


def scenario_fields(args: argparse.Namespace) -> dict:
    """The Scenario fields of the effect flags given (none when none is given). The rules
    (ranges, substep dividing the step) are the Scenario's, named by flag when it is made
    (`fxsmc.usage.scenario_usage_error`, or `with_effects`)."""
    out = {}
    for flag, (field, kind, _) in FLAGS.items():
        text = getattr(args, _dest(flag), None)
        if text is not None:
            out[field] = _value(flag, text, kind)
    return out


def with_effects(scenario, args: argparse.Namespace):
    """`scenario` with the effect flags of `args` (the same scenario when none is given);
    UsageError naming each bad flag and its value."""
    from cosim.scenario import ScenarioError

    fields = scenario_fields(args)
    if not fields:
        return scenario
    try:
        return dataclasses.replace(scenario, **fields)
    except ScenarioError as exc:
        raise scenario_usage_error(exc) from None
