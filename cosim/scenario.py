"""A run's full description, typed and validated; unknown keys are errors.

    Scenario(law="FxNTSMC", params="paper", ic="paper", uncertainty_scale=0.2, ...)
    Scenario.from_dict({...})      # from config / JSON; one message per problem
    scenario.to_dict()             # JSON-ready, round-trips through from_dict

Units are in the field names. The defaults are the paper's experiment (Section 4): s = 0.2,
p(0) = (-1.6, -1, -0.5) rad, dp(0) = 0, 20 s, h = 1 ms, 10 plant substeps.
"""

from __future__ import annotations

import math
import re
from dataclasses import asdict, dataclass, field, fields
from typing import Any

import controllers  # controllers.LAWS: the registry, read at each check
from controllers.params import PARAM_SETS
from cosim.run_limits import (  # noqa: F401 (the limits: also for callers, from here)
    MAX_DELAY_STEPS,
    MAX_SUBSTEPS,
    MAX_TOTAL_SUBSTEPS,
    RUN_MEMORY_BOUND_BYTES,
    limit_problems,
    run_bytes_per_step,
)
from plant.robot import MAX_VELOCITY_RPS
from plant.trajectory import (
    DEFAULT_SUBSTEPS,
    PAPER_DURATION_S,
    PAPER_INITIAL_STATE_RAD,
    PAPER_STEP_S,
)

ICS = ("paper", "on-path", "custom")
PLANTS = ("pybullet", "reference")
VIAS = ("python", "fmu")
REFERENCES = ("circle", "joint-sine")
IK_BRANCHES = ("nearest", "front-up", "front-down", "back-up", "back-down")
# Left out of `to_dict` when None (added after recordings existed that do not have them).
OPTIONAL_FIELDS = ("urdf_text", "plant_urdf_text", "friction_factors", "tau_ext_factors",
                   "tau_ext_phase_offset_rad", "disturbance_model", "friction_coulomb_nm",
                   "friction_viscous_nms", "tau_ext_modulated_nms", "tau_ext_cubic_nm",
                   "tau_ext_omega_rps", "tau_ext_phase_rad", "circle_center_m",
                   "circle_radius_m", "circle_omega_rps", "circle_drift_mps")
DISTURBANCE_MODELS = ("paper", "none")
# Per-joint coefficients of f_r + tau_d (plant.disturbance.PaperDisturbance), scalars of tau_d
# and of the circle; None (absent) is the paper's value, or the model's (`disturbance_model`)
DISTURBANCE_VECTORS = ("friction_coulomb_nm", "friction_viscous_nms", "tau_ext_modulated_nms",
                       "tau_ext_cubic_nm")
DISTURBANCE_SCALARS = ("tau_ext_omega_rps", "tau_ext_phase_rad")
CIRCLE_FIELDS = ("circle_center_m", "circle_radius_m", "circle_omega_rps", "circle_drift_mps")
# The implementation effects (issue 23, cosim.sensor) and their defaults, which are "off":
# a field at its default is left out of `to_dict`, so today's recordings read as before
EFFECT_DEFAULTS: dict[str, Any] = {"substep_s": None, "delay_steps": 0, "noise_q": 0.0,
                                   "noise_dq": 0.0, "noise_seed": 0, "encoder_counts": None}
NOISE_SEED_LIMIT = 1 << 63
# step_s / substep_s must be an integer to this relative tolerance
SUBSTEP_REL_TOL = 1e-9
class ScenarioError(ValueError):
    """Invalid scenario; `problems` lists one message per problem (key path and rule)."""

    def __init__(self, problems: list[str]):
        self.problems = list(problems)
        super().__init__("; ".join(self.problems))


@dataclass(frozen=True)
class Scenario:
    law: str = "FxNTSMC"
    params: str = "paper"                        # the named parameter set (param_set)
    robot: str = "arm3"          # arm3 (Table 2) | arm<N> (generated, N >= 1) | urdf (urdf_text)
    reference: str = "circle"                    # circle (Section 4; arm3 only) | joint-sine
    # IK branch of the circle: the one nearest p(0) at t = 0 (the paper's case), or a named one
    ik_branch: str = "nearest"  # nearest | front-up | front-down | back-up | back-down
    # Overrides of single parameters of the named set, e.g. {"beta": 3.0}.
    param_overrides: dict[str, float] = field(default_factory=dict)
    ic: str = "paper"                            # paper | on-path | custom (then q0_rad)
    q0_rad: tuple[float, ...] | None = None
    dq0_rps: tuple[float, ...] | None = None     # default zeros (the paper's dp(0) = 0)
    uncertainty_scale: float = 0.2               # s of the nominal model (1 - s) M
    disturbance_scale: float = 1.0               # factor on f_r + tau_d
    duration_s: float = PAPER_DURATION_S
    step_s: float = PAPER_STEP_S                 # communication step h
    substeps: int = DEFAULT_SUBSTEPS             # plant steps per communication step
    plant: str = "pybullet"
    via: str = "fmu"
    max_velocity_rps: float = MAX_VELOCITY_RPS   # |dq| beyond this stops the run as diverged
    # robot "urdf": the arm's URDF text (a fixed-base serial arm of revolute joints with a
    # link "ee"), kept in the scenario so that a recording says which arm it ran
    urdf_text: str | None = None
    # A sampled robot (the Monte Carlo study, cosim.monte_carlo): the plant's own arm as URDF
    # text (same joints as `robot`, other masses, CoMs, inertias, a payload) and its own
    # friction and external torque (per-joint factors on f_r and tau_d, an offset added to
    # tau_d's phase); the controller keeps the nominal model of `robot`. None: as `robot`.
    plant_urdf_text: str | None = None
    friction_factors: tuple[float, ...] | None = None
    tau_ext_factors: tuple[float, ...] | None = None
    tau_ext_phase_offset_rad: float | None = None
    # f_r + tau_d (plant.disturbance): the model the coefficients start from, None = "paper"
    # on the Table 2 arm (robot arm3) and "none" on any other arm (the paper's coefficients
    # are sized for Table 2's links: reports.deviations); then each coefficient given here
    # replaces the model's (per joint: Coulomb N m, viscous N m s, modulated N m s, cubic N m;
    # tau_d's angular frequency rad/s and phase rad). Absent: the model's, so every run
    # recorded before these fields existed is the same scenario.
    disturbance_model: str | None = None         # paper | none
    friction_coulomb_nm: tuple[float, ...] | None = None
    friction_viscous_nms: tuple[float, ...] | None = None
    tau_ext_modulated_nms: tuple[float, ...] | None = None
    tau_ext_cubic_nm: tuple[float, ...] | None = None
    tau_ext_omega_rps: float | None = None       # paper: 10 rad/s
    tau_ext_phase_rad: float | None = None       # paper: -20 rad
    # The circle reference (reference "circle"; plant.trajectory.CirclePath), None = the
    # paper's X = 0.85 - 0.01 t, Y = 0.2 + 0.2 sin(0.5 t), Z = 0.7 + 0.2 cos(0.5 t):
    circle_center_m: tuple[float, ...] | None = None  # (X, Y, Z) at t = 0: (0.85, 0.2, 0.7)
    circle_radius_m: float | None = None         # 0.2 m
    circle_omega_rps: float | None = None        # 0.5 rad/s (tool speed r omega = 0.1 m/s)
    circle_drift_mps: float | None = None        # dX/dt of the centre: -0.01 m/s
    # What a real controller meets (cosim.sensor; all off by default). substep_s: the
    # plant's substep (s) held at it, then substeps = step_s / substep_s (an integer);
    # delay_steps: the torque applied over [t_k, t_k+1] is the one computed from the
    # measurement of t_{k-d}; noise_q, noise_dq: sigma of white Gaussian noise on the
    # measured q (rad) and dq (rad/s), drawn from noise_seed; encoder_counts: q quantised
    # to 2 pi / N rad and dq the backward difference of the quantised q (no dq sensor).
    substep_s: float | None = None
    delay_steps: int = 0
    noise_q: float = 0.0
    noise_dq: float = 0.0
    noise_seed: int = 0
    encoder_counts: int | None = None

    def __post_init__(self) -> None:
        problems = _problems(self)
        if problems:
            raise ScenarioError(problems)
        object.__setattr__(self, "param_overrides",
                           {k: float(v) for k, v in sorted(self.param_overrides.items())})
        if self.q0_rad is not None:
            object.__setattr__(self, "q0_rad", tuple(float(x) for x in self.q0_rad))
        for name in ("dq0_rps", "friction_factors", "tau_ext_factors", *DISTURBANCE_VECTORS,
                     "circle_center_m"):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, tuple(float(x) for x in getattr(self, name)))
        for name in ("tau_ext_phase_offset_rad", *DISTURBANCE_SCALARS, *CIRCLE_FIELDS[1:]):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, float(getattr(self, name)))
        for name in ("noise_q", "noise_dq"):
            object.__setattr__(self, name, float(getattr(self, name)))
        if self.substep_s is not None:
            object.__setattr__(self, "substep_s", float(self.substep_s))
            object.__setattr__(self, "substeps", round(self.step_s / self.substep_s))

    @property
    def effects_on(self) -> bool:
        """A measurement effect or a delay is on (cosim.sensor): the loop measures through
        the chain and records what the law stepped on."""
        return bool(self.delay_steps or self.noise_q or self.noise_dq
                    or self.encoder_counts is not None)

    @property
    def n_steps(self) -> int:
        return int(round(self.duration_s / self.step_s))

    def initial_position(self, reference_q0) -> tuple[float, ...]:
        if self.ic == "paper":
            return PAPER_INITIAL_STATE_RAD
        if self.ic == "on-path":
            return tuple(float(x) for x in reference_q0)
        assert self.q0_rad is not None
        return self.q0_rad

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready; `urdf_text` and the sampled robot's fields only when set, so the
        scenarios of the generated arms (every workflow run) read as before they existed."""
        d = asdict(self)
        for k in ("q0_rad", "dq0_rps", "friction_factors", "tau_ext_factors",
                  *DISTURBANCE_VECTORS, "circle_center_m"):
            if d[k] is not None:
                d[k] = list(d[k])
        for k in OPTIONAL_FIELDS:
            if d[k] is None:
                del d[k]
        for k, default in EFFECT_DEFAULTS.items():
            if d[k] == default and type(d[k]) is type(default):
                del d[k]
        return d

    @classmethod
    def from_dict(cls, data: dict[str, Any], *, where: str = "scenario") -> Scenario:
        if not isinstance(data, dict):
            raise ScenarioError([f"{where}: must be a mapping, got {type(data).__name__}"])
        known = {f.name for f in fields(cls)}
        if "seed" in data:
            # `seed` was a field that nothing read (nothing in a run is random): recordings
            # and configs from before carry seed 0, which is dropped; any other value was
            # meant to change something and did not, so it is refused, saying so.
            if data["seed"] != 0 or isinstance(data["seed"], bool):
                raise ScenarioError([f"{where}.seed: {data['seed']!r} has no effect: `seed` is "
                                     "no longer a scenario key (nothing in a run is random; "
                                     "the Monte Carlo draws use studies.monte_carlo.seed)"])
            data = {k: v for k, v in data.items() if k != "seed"}
        unknown = sorted(set(data) - known)
        problems = [f"{where}.{k}: unknown key (known: {', '.join(sorted(known))})"
                    for k in unknown]
        if problems:
            raise ScenarioError(problems)
        try:
            return cls(**data)
        except ScenarioError as exc:
            raise ScenarioError([f"{where}.{p}" for p in exc.problems]) from None
        except TypeError as exc:
            raise ScenarioError([f"{where}: {exc}"]) from None


def _is_number(x) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


def _problems(s: Scenario) -> list[str]:
    p: list[str] = []

    def choice(name, options):
        v = getattr(s, name)
        if v not in options:
            p.append(f"{name}: {v!r} is not one of {', '.join(options)}")

    choice("law", controllers.LAWS)
    choice("params", PARAM_SETS)
    choice("ic", ICS)
    choice("plant", PLANTS)
    choice("via", VIAS)
    choice("reference", REFERENCES)
    choice("ik_branch", IK_BRANCHES)
    if not (isinstance(s.robot, str) and re.fullmatch(r"arm[1-9][0-9]?|urdf", s.robot)):
        p.append(f"robot: {s.robot!r} is not arm3, arm<N> (a generated N-joint arm) or urdf")
    elif s.reference == "circle" and s.robot != "arm3":
        p.append(f"reference: 'circle' needs robot arm3 (closed-form IK), got {s.robot!r}")
    if s.robot == "urdf" and not (isinstance(s.urdf_text, str) and s.urdf_text.strip()):
        p.append("urdf_text: required (the arm's URDF) when robot is 'urdf'")
    if s.robot != "urdf" and s.urdf_text is not None:
        p.append(f"urdf_text: given but robot is {s.robot!r}; use robot: urdf")
    if s.ik_branch != "nearest" and s.reference != "circle":
        p.append(f"ik_branch: {s.ik_branch!r} is a branch of the circle's IK; the "
                 f"{s.reference!r} reference has none")
    if not isinstance(s.param_overrides, dict):
        p.append("param_overrides: must be a mapping of parameter name to number")
    else:
        for k, v in s.param_overrides.items():
            if not _is_number(v):
                p.append(f"param_overrides.{k}: must be a finite number, got {v!r}")
    for name, lo, hi in (("uncertainty_scale", 0.0, 1.0), ("disturbance_scale", 0.0, math.inf)):
        v = getattr(s, name)
        if not _is_number(v):
            p.append(f"{name}: must be a finite number, got {v!r}")
        elif not (lo <= v < hi):
            p.append(f"{name}: {v!r} must satisfy {lo:g} <= {name} < {hi:g}")
    for name in ("duration_s", "step_s", "max_velocity_rps"):
        v = getattr(s, name)
        if not _is_number(v) or v <= 0:
            p.append(f"{name}: must be a finite number > 0, got {v!r}")
    if (_is_number(s.duration_s) and _is_number(s.step_s) and s.step_s > 0
            and s.duration_s > 0 and s.step_s > s.duration_s):
        p.append(f"step_s: {s.step_s!r} is longer than duration_s {s.duration_s!r}")
    if isinstance(s.substeps, bool) or not isinstance(s.substeps, int) or s.substeps < 1:
        p.append(f"substeps: must be an integer >= 1, got {s.substeps!r}")
    if not p:
        p += limit_problems(s)
    for name in ("q0_rad", "dq0_rps"):
        v = getattr(s, name)
        if v is None:
            continue
        if not isinstance(v, list | tuple) or not v or not all(_is_number(x) for x in v):
            p.append(f"{name}: must be a list of finite numbers (rad or rad/s), got {v!r}")
    if s.plant_urdf_text is not None and not (isinstance(s.plant_urdf_text, str)
                                              and s.plant_urdf_text.strip()):
        p.append("plant_urdf_text: must be the plant's URDF text (or absent: the robot's)")
    for name in ("friction_factors", "tau_ext_factors"):
        v = getattr(s, name)
        if v is not None and (not isinstance(v, list | tuple) or not v
                              or not all(_is_number(x) and x >= 0 for x in v)):
            p.append(f"{name}: must be a list of finite numbers >= 0 (one per joint), got {v!r}")
    v = s.tau_ext_phase_offset_rad
    if v is not None and not _is_number(v):
        p.append(f"tau_ext_phase_offset_rad: must be a finite number, got {v!r}")
    p += _disturbance_and_circle_problems(s)
    p += _effect_problems(s)
    if s.ic == "custom" and s.q0_rad is None:
        p.append("q0_rad: required when ic is 'custom'")
    if s.ic != "custom" and s.q0_rad is not None:
        p.append(f"q0_rad: given but ic is {s.ic!r}; use ic: custom")
    return p


def _disturbance_and_circle_problems(s: Scenario) -> list[str]:
    p: list[str] = []
    if s.disturbance_model is not None and s.disturbance_model not in DISTURBANCE_MODELS:
        p.append(f"disturbance_model: {s.disturbance_model!r} is not one of "
                 f"{', '.join(DISTURBANCE_MODELS)}")
    n = int(s.robot[3:]) if isinstance(s.robot, str) and s.robot[3:].isdigit() else None
    for name in DISTURBANCE_VECTORS:
        v = getattr(s, name)
        if v is None:
            continue
        if not isinstance(v, list | tuple) or not v or not all(_is_number(x) for x in v):
            p.append(f"{name}: must be a list of finite numbers (one per joint), got {v!r}")
        elif name.startswith("friction_") and min(v) < 0:
            p.append(f"{name}: friction must be >= 0 (it dissipates), got {list(v)!r}")
        elif n is not None and len(v) != n:
            p.append(f"{name}: {len(v)} values for the {n}-joint arm {s.robot}: one per joint")
    for name in DISTURBANCE_SCALARS + CIRCLE_FIELDS[1:]:
        v = getattr(s, name)
        if v is not None and not _is_number(v):
            p.append(f"{name}: must be a finite number, got {v!r}")
    if _is_number(s.circle_radius_m) and s.circle_radius_m <= 0:
        p.append(f"circle_radius_m: must be > 0, got {s.circle_radius_m!r}")
    c = s.circle_center_m
    if c is not None and (not isinstance(c, list | tuple) or len(c) != 3
                          or not all(_is_number(x) for x in c)):
        p.append(f"circle_center_m: must be three finite numbers (X, Y, Z in m), got {c!r}")
    given = [name for name in CIRCLE_FIELDS if getattr(s, name) is not None]
    if given and s.reference != "circle":
        p.append(f"{given[0]}: a property of the circle reference; the {s.reference!r} "
                 f"reference has none")
    return p


def _is_int(x) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def _effect_problems(s: Scenario) -> list[str]:
    """The implementation effects' rules (cosim.sensor), one line per problem."""
    p: list[str] = []
    if not _is_int(s.delay_steps) or s.delay_steps < 0:
        p.append(f"delay_steps: must be an integer >= 0 (controller steps), got "
                 f"{s.delay_steps!r}")
    elif s.delay_steps > MAX_DELAY_STEPS:
        p.append(f"delay_steps: {s.delay_steps} is more than {MAX_DELAY_STEPS} (the torques "
                 f"Sensor.fmu holds; fxsmc run takes the same)")
    elif (s.delay_steps and _is_number(s.duration_s) and _is_number(s.step_s)
          and s.step_s > 0 and s.delay_steps >= s.duration_s / s.step_s - 0.5):
        p.append(f"delay_steps: {s.delay_steps} is not shorter than the run's "
                 f"{round(s.duration_s / s.step_s)} steps: the law's torque would never reach "
                 f"the plant")
    for name, unit in (("noise_q", "rad"), ("noise_dq", "rad/s")):
        v = getattr(s, name)
        if not _is_number(v) or v < 0:
            p.append(f"{name}: must be a finite number >= 0 ({unit}), got {v!r}")
    if not _is_int(s.noise_seed) or not 0 <= s.noise_seed < NOISE_SEED_LIMIT:
        p.append(f"noise_seed: must be an integer in [0, 2^63), got {s.noise_seed!r}")
    n = s.encoder_counts
    if n is not None and (not _is_int(n) or n < 2):
        p.append(f"encoder_counts: must be an integer >= 2 (counts per revolution), got {n!r}")
    sub = s.substep_s
    if sub is None:
        return p
    if not _is_number(sub) or sub <= 0:
        p.append(f"substep_s: must be a finite number > 0 (s), got {sub!r}")
    elif _is_number(s.step_s) and s.step_s > 0:
        ratio = s.step_s / sub
        whole = round(ratio)
        if whole < 1 or abs(ratio - whole) > SUBSTEP_REL_TOL * ratio:
            p.append(f"substep_s: {sub!r} does not divide step_s {s.step_s!r} into a whole "
                     f"number of substeps (step_s / substep_s = {ratio:.12g})")
        elif (_is_int(s.substeps) and s.substeps != Scenario.substeps
              and s.substeps != whole):
            p.append(f"substeps: {s.substeps!r} disagrees with step_s / substep_s = {whole} "
                     f"({s.step_s!r} / {sub!r}); give one of them")
    return p
