"""The Monte Carlo study: from the config's `studies.monte_carlo` to one scenario per sample.

    studies:
      monte_carlo:
        laws: [FxNTSMC, ...]      params: [paper, ...]
        samples: 30               # N per law and set; 10000 is this one value
        seed: 0                   # sample i draws from SeedSequence([seed, i])
        uncertainty_scale: 0.2    # the controller's nominal model: Table 2 x (1 - s)
        ic: paper                 # the initial position the sampled offset is added to
        duration_s: 20.0          # optional: else defaults.duration_s
        distributions: {mass_rel: [-0.2, 0.2], ...}   # plant.perturbation.DISTRIBUTIONS

    study = study_from_config(config)      # None without the study; MonteCarloError if bad
    study.samples_list()                   # [(law, set, i), ...], N x laws x sets
    study.label(law, pset)                 # the set with the law's gains: 'paper', 'paper-K26'
    study.path(results, law, label, i)     # results/monte_carlo/<law>/<label>/sample<i:05d>.json
    spec = study.job_spec(law, label, i)   # JSON-ready: everything sample i depends on
    scenario, sample = sample_scenario(spec)

Each sample is a scenario whose plant is the sampled robot (`plant.perturbation`: its own
URDF, friction and external torque, `Scenario.plant_urdf_text` and the factors) while the
controller keeps the nominal model of Table 2 (scaled by 1 - s). A job's spec holds neither N
nor the other laws and sets, so adding samples (or a law) leaves every existing job as it is.
A law's `gains:` that change the set name its samples' folder (`cosim.labels.set_label`, as
the runs' folders): a variation never overwrites the set's samples, and going back to the
set's values finds them again.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cosim.labels import effective_overrides, set_label
from cosim.scenario import Scenario, ScenarioError
from plant.perturbation import RobotSample, distribution_problems, parse_distributions

MONTE_CARLO_STUDY = "monte_carlo"
BASE_ICS = ("paper", "on-path")


# Samples per law and set, at most: generous but finite, refused up front (the CLI, the
# workflow's config check). A 20 s sample costs about 8 s of CPU (README, Performance:
# 7.4 CPU s a 20 s run, plus the job's share); 10^6 samples for each of the 4 laws x 2 sets
# are 6.4e7 CPU s, a week of 100 cores: more than that is a mistake, not a study.
MAX_SAMPLES = 1_000_000


class MonteCarloError(ValueError):
    """A bad Monte Carlo study; one message per problem, each naming its key."""

    def __init__(self, problems: list[str]):
        self.problems = list(problems)
        super().__init__("; ".join(self.problems))


@dataclass(frozen=True)
class MonteCarloStudy:
    laws: tuple[str, ...]
    params: tuple[str, ...]
    samples: int
    seed: int
    uncertainty_scale: float
    ic: str
    distributions: dict[str, list[float]]
    defaults: dict[str, Any] = field(default_factory=dict)  # scenario fields of every sample
    gains: dict[str, dict[str, float]] = field(default_factory=dict)

    def samples_list(self) -> list[tuple[str, str, int]]:
        return [(law, pset, i) for law in self.laws for pset in self.params
                for i in range(self.samples)]

    def overrides(self, law: str, pset: str) -> dict[str, float]:
        """The law's gains that change the set (those equal to the set's values are none)."""
        return effective_overrides(law, pset, self.gains.get(law) or {})

    def label(self, law: str, pset: str) -> str:
        """The set with the law's overrides, as the runs' folders name it ('paper-K26')."""
        return set_label(pset, self.overrides(law, pset))

    @staticmethod
    def path(results: str | Path, law: str, label: str, i: int) -> Path:
        return Path(results) / "monte_carlo" / law / label / f"sample{i:05d}.json"

    def sample_files(self, results: str | Path) -> list[Path]:
        """Every sample file of the study, each in its law's and label's folder."""
        return [self.path(results, law, self.label(law, pset), i)
                for law, pset, i in self.samples_list()]

    def job_spec(self, law: str, label: str, i: int) -> dict[str, Any]:
        """Sample i of `law` with the set named by `label` (a set's name or its label).
        `label` is in the spec only when the overrides change the set, so the paper's sets
        keep the specs (and the jobs) they had."""
        pset = next((p for p in self.params if self.label(law, p) == label), label)
        spec = {"law": law, "params": pset, "sample": int(i), "seed": self.seed,
                "uncertainty_scale": self.uncertainty_scale, "ic": self.ic,
                "distributions": {k: list(v) for k, v in sorted(self.distributions.items())},
                "defaults": dict(sorted(self.defaults.items())),
                "param_overrides": dict(sorted(self.overrides(law, pset).items()))}
        if self.label(law, pset) != pset:
            spec["label"] = self.label(law, pset)
        return spec


def _where(key: str) -> str:
    return f"studies.{MONTE_CARLO_STUDY}.{key}"


def _study(config: dict[str, Any]) -> tuple[MonteCarloStudy | None, list[str]]:
    spec = (config.get("studies") or {}).get(MONTE_CARLO_STUDY)
    if spec is None:
        return None, []
    if not isinstance(spec, dict):
        return None, [f"studies.{MONTE_CARLO_STUDY}: must be a mapping"]
    problems: list[str] = []
    n = spec.get("samples")
    if isinstance(n, bool) or not isinstance(n, int) or n <= 0:
        problems.append(f"{_where('samples')}: must be an integer >= 1, got {n!r}")
    elif n > MAX_SAMPLES:
        problems.append(f"{_where('samples')}: {n} is more than {MAX_SAMPLES} per law and "
                        f"set (a week of a 100-core cluster for the eight laws and sets)")
    seed = spec.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        problems.append(f"{_where('seed')}: must be an integer >= 0, got {seed!r}")
    ic = spec.get("ic", "paper")
    if ic not in BASE_ICS:
        problems.append(f"{_where('ic')}: {ic!r} is not one of {', '.join(BASE_ICS)}")
    dists = spec.get("distributions", {})
    problems += distribution_problems(dists, _where("distributions"))
    laws, psets = spec.get("laws"), spec.get("params")
    for key, value in (("laws", laws), ("params", psets)):
        if not isinstance(value, list) or not value:
            problems.append(f"{_where(key)}: must be a non-empty list")
    if problems:
        return None, problems
    defaults = dict(config.get("defaults") or {})
    if "duration_s" in spec:
        defaults["duration_s"] = spec["duration_s"]
    study = MonteCarloStudy(
        laws=tuple(laws), params=tuple(psets), samples=n, seed=seed,
        uncertainty_scale=float(spec.get("uncertainty_scale", 0.2)), ic=ic,
        distributions={k: [float(v[0]), float(v[1])] for k, v in dists.items()},
        defaults=defaults, gains={k: dict(v or {}) for k, v in (config.get("gains") or {}).items()})
    # every law and set once (sample 0): a scenario the sweep's checks accept
    from cosim.parts import law_params, robot_for

    for law in study.laws:
        for pset in study.params:
            try:
                scenario, _ = sample_scenario(study.job_spec(law, pset, 0))
                law_params(scenario, robot_for(scenario).n_dof)
            except ScenarioError as exc:  # from_dict already names studies.monte_carlo
                problems += list(exc.problems)
            except ValueError as exc:
                problems.append(f"studies.{MONTE_CARLO_STUDY} ({law}, {pset}): {exc}")
    return (None if problems else study), problems


def study_problems(config: dict[str, Any]) -> list[str]:
    """Every problem of the config's Monte Carlo study (none without the study)."""
    return _study(config)[1]


def study_from_config(config: dict[str, Any]) -> MonteCarloStudy | None:
    study, problems = _study(config)
    if problems:
        raise MonteCarloError(problems)
    return study


def sample_scenario(spec: dict[str, Any]) -> tuple[Scenario, RobotSample]:
    """Sample `spec["sample"]`'s scenario and draws: a pure function of the spec."""
    from cosim.parts import arm_for, reference_for, robot_for
    from plant.perturbation import sample_robot
    from plant.trajectory import PAPER_INITIAL_STATE_RAD
    from plant.urdf import write_urdf

    kw = dict(spec.get("defaults") or {}, law=spec["law"], params=spec["params"],
              param_overrides=dict(spec.get("param_overrides") or {}),
              uncertainty_scale=float(spec["uncertainty_scale"]))
    nominal = Scenario.from_dict(kw, where=f"studies.{MONTE_CARLO_STUDY}")
    robot = robot_for(nominal)
    dists = parse_distributions(spec.get("distributions") or {},
                                _where("distributions"))
    sample = sample_robot(robot, dists, int(spec["seed"]), int(spec["sample"]))
    base = (PAPER_INITIAL_STATE_RAD if spec.get("ic", "paper") == "paper"
            else reference_for(nominal, arm_for(nominal)).on_path_initial_state())
    if len(base) != len(sample.ic_offset_rad):
        raise ScenarioError([f"{_where('ic')}: {spec.get('ic', 'paper')!r} gives "
                             f"{len(base)} joint angles for a {len(sample.ic_offset_rad)}-joint "
                             f"robot (ic_offset_rad draws one per joint); use ic: on-path"])
    if any(sample.ic_offset_rad):
        kw["ic"] = "custom"
        kw["q0_rad"] = tuple(float(a) + b for a, b in zip(base, sample.ic_offset_rad,
                                                            strict=True))
    else:  # no offset: the named initial condition itself
        kw["ic"] = spec.get("ic", "paper")
    kw.update(plant_urdf_text=write_urdf(sample.robot, tool_payload_kg=sample.payload_kg),
              friction_factors=sample.friction_factors, tau_ext_factors=sample.tau_ext_factors,
              tau_ext_phase_offset_rad=sample.tau_ext_phase_offset_rad)
    return Scenario.from_dict(kw, where=f"studies.{MONTE_CARLO_STUDY}"), sample
