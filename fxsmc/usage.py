"""What every `fxsmc` command shares for bad input: the one-line, exit-2 error and the
parsing of comma-separated numbers (`--q0 a,b,c`, `--set NAME=VALUE`, `--window T0,T1`)."""

from __future__ import annotations

import math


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
        raise UsageError(f"{option} {text!r}: expected {n} numbers, got {len(vals)}")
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
