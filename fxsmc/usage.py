"""What every `fxsmc` command shares for bad input: the one-line, exit-2 error and the
parsing of comma-separated numbers (`--q0 a,b,c`, `--set NAME=VALUE`, `--window T0,T1`)."""

from __future__ import annotations

import math
import sys


class UsageError(Exception):
    """Bad input the user can fix; printed as one line, exit code 2."""


def check_out(option: str, path) -> None:
    """UsageError when an output `path` cannot be written (`filerules.output_problem`: a
    source folder, a parent that is a file, a folder where nothing can be created)."""
    from filerules import output_problem

    problem = output_problem(option, path)
    if problem:
        raise UsageError(problem)


def _floats(option: str, text: str, n: int | None = None) -> list[float]:
    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        raise UsageError(f"{option} {text!r}: expected comma-separated numbers") from None
    if n is not None and len(vals) != n:
        want = "one number" if n == 1 else f"{n} numbers"
        raise UsageError(f"{option} {text!r}: expected {want}, got {len(vals)}")
    if not all(math.isfinite(v) for v in vals):
        raise UsageError(f"{option} {text!r}: every value must be finite")
    return vals


def parse_overrides(items: list[str]) -> dict[str, float]:
    """`--set NAME=VALUE` (repeatable) as {NAME: VALUE}: a finite number for a named
    parameter; anything else is a UsageError naming the item, also a name given twice (one
    flag is one override: the last silently winning would hide a typo)."""
    overrides = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise UsageError(f"--set {item!r}: expected NAME=VALUE, e.g. --set beta=3")
        if name.strip() in overrides:
            raise UsageError(f"--set {name.strip()}: given twice ({name.strip()}="
                             f"{overrides[name.strip()]:g} and {item}); give it once")
        overrides[name.strip()] = _floats(f"--set {name.strip()}", value, 1)[0]
    return overrides


# a Scenario field -> the flag that sets it (a field not here is its own flag, --<field>)
SCENARIO_FLAGS = {"uncertainty_scale": "--scale", "disturbance_scale": "--disturbance-scale",
                  "duration_s": "--duration", "step_s": "--step", "substeps": "--substeps",
                  "q0_rad": "--q0", "dq0_rps": "--dq0", "ik_branch": "--ik-branch",
                  "urdf_text": "--urdf",
                  # fxsmc/run_options.py: the disturbance's coefficients and the circle
                  "disturbance_model": "--disturbance-model",
                  "friction_coulomb_nm": "--friction-coulomb",
                  "friction_viscous_nms": "--friction-viscous",
                  "tau_ext_modulated_nms": "--tau-ext-modulated",
                  "tau_ext_cubic_nm": "--tau-ext-cubic", "tau_ext_omega_rps": "--tau-ext-omega",
                  "tau_ext_phase_rad": "--tau-ext-phase", "circle_center_m": "--circle-center",
                  "circle_radius_m": "--circle-radius", "circle_omega_rps": "--circle-omega",
                  "circle_drift_mps": "--circle-drift",
                  # fxsmc/effect_options.py: the implementation effects
                  "substep_s": "--substep", "delay_steps": "--delay-steps",
                  "noise_q": "--noise-q", "noise_dq": "--noise-dq", "noise_seed": "--noise-seed",
                  "encoder_counts": "--encoder-counts"}


def scenario_usage_error(exc) -> UsageError:
    """A cosim.scenario.ScenarioError as one line naming each bad flag: "--scale: <rule>;
    --duration: <rule>" (its problems are "<field>: <rule>")."""
    msgs = []
    for prob in exc.problems:
        key, _, rule = prob.partition(":")
        msgs.append(f"{SCENARIO_FLAGS.get(key, '--' + key)}:{rule}")
    return UsageError("; ".join(msgs))


def warnings_as_ours(name: str):
    """(a warnings.catch_warnings() context, a showwarning that prints each warning as one
    line of ours, each text once: "fxsmc run: warning: ...", not Python's
    "<string>:14: ParameterWarning: ..." once per parameter set made)."""
    import warnings

    seen: set[str] = set()

    def show(message, category, filename, lineno, file=None, line=None):
        text = (str(message).strip().splitlines() or [category.__name__])[0]
        if text not in seen:
            seen.add(text)
            print(f"{name}: warning: {text}", file=sys.stderr)

    return warnings.catch_warnings(), show


# Fields a summary line leaves out: named otherwise (the law, the set and its overrides; the
# arm by --urdf), shown by the line itself (the steps), or not a change of the experiment
# (via: the same torques; the sampled robot of a Monte Carlo sample is its own line).
_SUMMARY_SKIP = {"law", "params", "param_overrides", "duration_s", "via", "robot",
                 "reference", "urdf_text", "plant_urdf_text", "friction_factors",
                 "tau_ext_factors", "tau_ext_phase_offset_rad", "max_velocity_rps"}


def scenario_summary(scenario, skip=()) -> str:
    """What a run is in a summary line: the set, its --set overrides, then every flag whose
    value is not Scenario's default, as the flag and its value: "paper, beta=3,
    --circle-radius 0.15, --delay-steps 2"; "paper" for the paper's experiment. `skip`:
    fields the command's own line shows or does not take (system build: plant, step_s)."""
    import dataclasses
    import re

    parts = [scenario.params, *(f"{k}={v:g}" for k, v in scenario.param_overrides.items())]
    if scenario.urdf_text is not None:
        m = re.search(r"<robot\s+name=\"([^\"]*)\"", scenario.urdf_text)
        parts.append(f"--urdf (arm {m.group(1) if m else '?'})")
    for f in dataclasses.fields(scenario):
        value = getattr(scenario, f.name)
        default = (f.default_factory() if f.default is dataclasses.MISSING  # type: ignore[misc]
                   else f.default)
        if (f.name in _SUMMARY_SKIP or f.name in skip or value == default
                or (f.name == "ic" and value == "custom")  # --q0 says it
                or (f.name == "substeps" and scenario.substep_s is not None)):  # --substep
            continue
        text = (",".join(f"{x:g}" for x in value) if isinstance(value, tuple) else
                f"{value:g}" if isinstance(value, float) else str(value))
        parts.append(f"{SCENARIO_FLAGS.get(f.name, '--' + f.name.replace('_', '-'))} {text}")
    return ", ".join(parts)
