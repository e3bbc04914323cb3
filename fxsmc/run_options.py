"""`fxsmc run`'s options for the disturbance and the circle reference (Scenario fields of
the same names; absent = the paper's values, so a run without them is the run it was):

    --disturbance-model {paper,none}      f_r + tau_d to start from (default: paper on the
                                          Table 2 arm, none on any other arm)
    --friction-coulomb C1,..,Cn           N m      0.1 sign(dq_i) in the paper
    --friction-viscous V1,..,Vn           N m s    2 dq_i
    --tau-ext-modulated A1,..,An          N m s    a_i sin(w t + phase) dq_i, a = 2.5,2.3,3.5
    --tau-ext-cubic K1,..,Kn              N m      c_i q_i^3, c = (-2.2, -4.2, 3.2)
    --tau-ext-omega W / --tau-ext-phase P rad/s, rad   10, -20
    --circle-center X,Y,Z                 m        the centre at t = 0: (0.85, 0.2, 0.7)
    --circle-radius R                     m        0.2
    --circle-omega W                      rad/s    0.5 (tool speed R W = 0.1 m/s)
    --circle-drift V                      m/s      dX/dt of the centre: -0.01
"""

from __future__ import annotations

import argparse

from cosim.scenario import DISTURBANCE_MODELS
from fxsmc.usage import SCENARIO_FLAGS, UsageError, _floats

# flag -> (Scenario field, per joint / 3 values / a scalar, help)
VECTORS = {
    "--friction-coulomb": ("friction_coulomb_nm", "Coulomb friction per joint in N m "
                           "(times sign dq; paper 0.1)"),
    "--friction-viscous": ("friction_viscous_nms", "viscous friction per joint in N m s "
                           "(paper 2)"),
    "--tau-ext-modulated": ("tau_ext_modulated_nms", "external torque's modulated term per "
                            "joint in N m s (times sin(omega t + phase) dq; paper 2.5,2.3,3.5)"),
    "--tau-ext-cubic": ("tau_ext_cubic_nm", "external torque's q^3 term per joint in N m "
                        "(paper -2.2,-4.2,3.2)"),
}
SCALARS = {
    "--tau-ext-omega": ("tau_ext_omega_rps", "external torque's angular frequency in rad/s "
                        "(paper 10)"),
    "--tau-ext-phase": ("tau_ext_phase_rad", "external torque's phase in rad (paper -20)"),
    "--circle-radius": ("circle_radius_m", "the circle's radius in m (paper 0.2)"),
    "--circle-omega": ("circle_omega_rps", "the circle's angular speed in rad/s (paper 0.5)"),
    "--circle-drift": ("circle_drift_mps", "the circle centre's speed along X in m/s "
                       "(paper -0.01)"),
}
FLAGS = {field: flag for flag, (field, _) in {**VECTORS, **SCALARS}.items()} | {
    "circle_center_m": "--circle-center", "disturbance_model": "--disturbance-model"}


def _dest(flag: str) -> str:
    return flag[2:].replace("-", "_")


def add_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("disturbance and reference (default: the paper's Section 4)")
    g.add_argument("--disturbance-model", choices=DISTURBANCE_MODELS,
                   help="friction + external torque to start from: paper (joint i takes the "
                        "paper's joint (i mod 3)) or none; default paper on the Table 2 arm, "
                        "none on any other arm (the paper's are sized for Table 2's links)")
    for flag, (_, text) in VECTORS.items():
        g.add_argument(flag, metavar="V1,...", help=text)
    for flag, (_, text) in SCALARS.items():
        g.add_argument(flag, type=float, metavar="X", help=text)
    g.add_argument("--circle-center", metavar="X,Y,Z",
                   help="the circle's centre at t = 0 in m (paper 0.85,0.2,0.7)")


def scenario_fields(args: argparse.Namespace, n: int) -> dict:
    """The Scenario fields the options give (none when none is given)."""
    out: dict = {}
    if args.disturbance_model is not None:
        out["disturbance_model"] = args.disturbance_model
    for flag, (field, _) in VECTORS.items():
        text = getattr(args, _dest(flag))
        if text is not None:
            out[field] = tuple(_floats(flag, text, n))
    for flag, (field, _) in SCALARS.items():
        value = getattr(args, _dest(flag))
        if value is not None:
            out[field] = tuple(_floats(flag, repr(value), 1))[0]
    if args.circle_center is not None:
        out["circle_center_m"] = tuple(_floats("--circle-center", args.circle_center, 3))
    return out


def check(scenario) -> None:
    """UsageError naming the flags if the circle is out of the arm's reach."""
    from cosim.parts import check_parts
    from plant.trajectory import CirclePath

    try:
        check_parts(scenario)
    except ValueError as exc:
        fields, _, rule = str(exc).partition(": ")
        flags = ", ".join(SCENARIO_FLAGS.get(f.strip(), f.strip()) for f in fields.split(","))
        if fields == "duration_s":  # the paper's circle, run past 20 s
            flags = (f"--duration {scenario.duration_s:g}: the paper's circle drifts along X "
                     f"at {CirclePath().x_rate_mps:g} m/s;")
            # out of reach, or through the shoulder's singular axis: say which
            what = ("it passes the shoulder's singular axis" if "singular" in rule
                    else "it leaves the arm's reach")
            rule = rule.replace("the point", f"{what}: the point", 1)
        raise UsageError(f"{flags}{'' if flags.endswith(';') else ':'} {rule}") from None
