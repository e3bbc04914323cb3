"""From the workflow's config to the list of runs: studies x laws x sets x ICs x scales.

A config (workflows/config.yaml, schema workflows/config.schema.yaml) has
    defaults:             scenario fields shared by every run (duration_s, step_s, ...)
    gains:                per-law parameter overrides applied to every run of that law
    initial_conditions:   named ICs besides the built-in `paper` and `on-path`:
                          NAME: {offset_rad: [..]}, q0 = p_d(0) + offset
    studies:              NAME: {laws, params, ics, scales, overrides?, ik_branch?,
                                 step_s?, and the implementation effects?}
                          (`implementation`: also axes, params_by_law: one effect at a
                          time around the centre, cosim/implementation.py)
                          (but `monte_carlo`: samples of uncertain robots, not runs:
                          cosim.monte_carlo, checked here with the rest)
                          overrides: a list of parameter dicts, one variant each
                          ik_branch: the circle's IK branch (default: nearest p(0));
                          a named branch suffixes the IC label, e.g. `paper-front-up`
                          step_s, substep_s, delay_steps, noise_q, noise_dq, noise_seed,
                          encoder_counts: scenario keys of the study's runs (over
                          `defaults`; cosim/sensor.py). Each effect that is on, and a
                          study's step_s that is not the defaults', suffixes the run label
                          (`cosim.labels.effects_label`): `paper-delay_steps2`
Each run is identified by its path results/runs/<law>/<params>/<ic>/s<scale>/run.mcap;
<params> is the run label (`RunSpec.run_label`): the parameter set's name (`param_set`),
followed by `-name<value>` for each override that differs from the set (e.g. `paper-beta3`).
Runs that several studies share are simulated once; two studies asking for the same path
with different scenarios is an error.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cosim.config_schema import (  # noqa: F401 (schema_problems, load_schema: used from here)
    ConfigProblems,
    active_studies,
    load_schema,
    nearest,
    schema_problems,
    typed,
)
from cosim.implementation import axis_points, study_laws, study_sets
from cosim.labels import effective_overrides, effects_label, set_label
from cosim.monte_carlo import MONTE_CARLO_STUDY, study_problems
from cosim.scenario import EFFECT_DEFAULTS, Scenario, ScenarioError

BUILTIN_ICS = ("paper", "on-path")
# scenario keys a study may set for its own runs (over `defaults`)
STUDY_SCENARIO_KEYS = ("step_s", *EFFECT_DEFAULTS)


class SweepError(ConfigProblems):
    """A bad sweep configuration; one line per problem, each naming its key path."""


def scale_label(s: float) -> str:
    return f"s{float(s):g}"


@dataclass(frozen=True)
class RunSpec:
    law: str
    run_label: str
    ic: str
    scale: float
    scenario: Scenario
    studies: tuple[str, ...] = field(default=())
    # (study, axis, value) of each axis point the run is (cosim.implementation): the
    # centre of a study with axes is on every axis
    axes: tuple[tuple[str, str, Any], ...] = field(default=())

    @property
    def key(self) -> str:
        return f"{self.law}/{self.run_label}/{self.ic}/{scale_label(self.scale)}"

    def path(self, results: str | Path = "results") -> Path:
        return Path(results) / "runs" / self.key / "run.mcap"


def _reference_q0(defaults: dict[str, Any]):
    """p_d(0) of the defaults' circle (the paper's without circle_* keys)."""
    from cosim.parts import reference_for
    from cosim.scenario import CIRCLE_FIELDS
    from plant.robot import TABLE2_ARM

    circle = {k: v for k, v in defaults.items() if k in CIRCLE_FIELDS}
    try:
        return reference_for(Scenario(**circle), TABLE2_ARM).on_path_initial_state()
    except ValueError:  # a bad circle: every run's scenario check names it
        from plant.trajectory import paper_reference

        return paper_reference().on_path_initial_state()


def expand(config: dict[str, Any]) -> dict[str, RunSpec]:
    """All runs of the config, keyed by `RunSpec.key` (ordered as the studies list them)."""
    problems, gains = _gain_problems(config.get("gains", {}) or {})
    # a bad gain is named once, as gains.<law>.<name>, not again by every study it reaches
    config = {**config, "gains": gains}
    defaults = dict(config.get("defaults", {}))
    if "seed" in defaults:  # the removed key: checked once, as defaults.seed, not per study
        try:
            Scenario.from_dict({"seed": defaults.pop("seed")}, where="defaults")
        except ScenarioError as exc:
            problems += exc.problems
    ics = config.get("initial_conditions", {}) or {}
    for name in ics:
        if name in BUILTIN_ICS:
            problems.append(f"initial_conditions.{name}: '{name}' is built in; pick another name")
    # the defaults alone, once: a bad default is named as defaults.<key>, not again by every
    # study that inherits it (_inherited drops those)
    try:
        Scenario.from_dict(dict(defaults), where="defaults")
        default_problems: set[str] = set()
    except ScenarioError as exc:
        problems += exc.problems
        default_problems = {p.removeprefix("defaults.") for p in exc.problems}
    q_ref = None
    runs: dict[str, RunSpec] = {}
    for study, spec in (config.get("studies") or {}).items():
        if study == MONTE_CARLO_STUDY:
            continue
        variants = spec.get("overrides") or [{}]
        points = axis_points(spec, defaults)
        for law in study_laws(spec):
            for param_set in study_sets(spec, law):
                for variant_i, variant in enumerate(variants):
                    overrides = effective_overrides(law, param_set,
                                                    {**(gains.get(law) or {}), **variant})
                    for ic, scale, point in ((i, s, p) for i in spec["ics"]
                                             for s in spec["scales"] for p in points):
                        where = (f"studies.{study}" + (f".overrides[{variant_i}]"
                                 if spec.get("overrides") else "")
                                 + (f".axes.{point.axis}" if point.axis else ""))
                        kw = dict(defaults, law=law, params=param_set,
                                  param_overrides=overrides, uncertainty_scale=float(scale))
                        # a study with axes holds its substep_s on the step_s axis only
                        # (its points carry it), so that its centre is the defaults' run
                        held = "step_s" in (spec.get("axes") or {})
                        kw.update({k: spec[k] for k in STUDY_SCENARIO_KEYS if k in spec
                                   and not (k == "substep_s" and held)})
                        if "substep_s" in point.fields:
                            kw.pop("substeps", None)  # the held substep gives the count
                        kw.update(point.fields)
                        branch = spec.get("ik_branch", "nearest")
                        if branch != "nearest":
                            kw["ik_branch"] = branch
                        if ic in BUILTIN_ICS:
                            kw["ic"] = ic
                        elif ic in ics:
                            if q_ref is None:
                                q_ref = _reference_q0(defaults)
                            if branch != "nearest":
                                problems.append(f"{where}.ics: offsets ({ic!r}) are "
                                                "defined on the nearest branch only")
                                continue
                            off = ics[ic]["offset_rad"]
                            if len(off) != len(q_ref):
                                problems.append(f"initial_conditions.{ic}.offset_rad: "
                                                f"needs {len(q_ref)} entries")
                                continue
                            kw["ic"] = "custom"
                            kw["q0_rad"] = tuple(float(a) + float(b)
                                                 for a, b in zip(q_ref, off, strict=True))
                        else:
                            problems.append(f"{where}.ics: unknown initial condition "
                                            f"{ic!r} (define it under initial_conditions)")
                            continue
                        try:
                            scenario = Scenario.from_dict(kw, where=where)
                            _check_params(scenario)
                        except ScenarioError as exc:
                            problems += [p for p in exc.problems if not _inherited(
                                p, where, default_problems, kw, defaults)]
                            continue
                        except ValueError as exc:
                            problems.append(_gain_source(str(exc), where, law, gains.get(law),
                                                         variant))
                            continue
                        label = set_label(param_set, overrides) + _effects_label(
                            scenario, {**spec, **point.fields}, defaults)
                        ic_label = ic if branch == "nearest" else f"{ic}-{branch}"
                        axes = ((study, point.axis, point.value),) if point.axis else ()
                        rs = RunSpec(law, label, ic_label, float(scale), scenario, (study,),
                                     axes)
                        old = runs.get(rs.key)
                        if old is None:
                            runs[rs.key] = rs
                        elif old.scenario != scenario:
                            problems.append(f"{where}: run {rs.key} is also defined by "
                                            f"{', '.join(old.studies)} with another scenario")
                        else:
                            runs[rs.key] = RunSpec(
                                old.law, old.run_label, old.ic, old.scale, old.scenario,
                                # an axis centre is one run of its study, not one per axis
                                old.studies + ((study,) if not (axes and study in old.studies)
                                               else ()),
                                old.axes + axes)
    problems += study_problems(config)
    if problems:
        raise SweepError(sorted(set(problems), key=problems.index))
    return runs


def _effects_label(scenario: Scenario, spec: dict, defaults: dict) -> str:
    """The run label's suffix of the effects that are on: a study's step_s that differs
    from the defaults' (so a study at the defaults' h shares their runs), then each effect
    field away from its default (EFFECT_DEFAULTS order)."""
    on = {}
    if "step_s" in spec and scenario.step_s != defaults.get("step_s", Scenario.step_s):
        on["step_s"] = scenario.step_s
    for k, default in EFFECT_DEFAULTS.items():
        if getattr(scenario, k) != default:
            on[k] = getattr(scenario, k)
    return effects_label(on)


def _gain_problems(gains: dict[str, Any]) -> tuple[list[str], dict[str, dict]]:
    """(one line per gain that names no parameter of its law, the gains without them)."""
    from dataclasses import fields

    from controllers import PARAM_CLASSES

    problems, good = [], {}
    for law, over in gains.items():
        if law not in PARAM_CLASSES or not isinstance(over, dict):
            good[law] = over  # the schema names it
            continue
        known = sorted({f.name for f in fields(PARAM_CLASSES[law])} - {"uncertainty_scale"})
        good[law] = {}
        for name, value in over.items():
            if name in known:
                good[law][name] = value
            else:
                problems.append(f"gains.{law}.{name}: {law} has no parameter {name!r}"
                                f"{nearest(name, known)}; its parameters: {', '.join(known)} "
                                "(the uncertainty scale is each study's own)")
    return problems, good


def _inherited(problem: str, where: str, default_problems: set[str], kw: dict,
               defaults: dict) -> bool:
    """A study's problem that is a default's, already named as defaults.<key>."""
    rest = problem.removeprefix(f"{where}.")
    key = rest.partition(":")[0]
    return (rest in default_problems and key in defaults
            and kw.get(key) is defaults[key])


def _gain_source(message: str, where: str, law: str, gains: dict | None,
                 variant: dict) -> str:
    """A parameter rule's message ("NFTSMC2.K2 = -1 violates ...") named by the key the
    user wrote: gains.<law>.<name> when the value is the config's gains', else the study."""
    import re

    m = re.match(rf"{re.escape(law)}\.(\w+)(?:\[\d+\])? = ", message)
    if m and m.group(1) in (gains or {}) and m.group(1) not in variant:
        return f"gains.{law}.{m.group(1)}: {message[len(law) + 1:]}"
    return f"{where}: {message}"


def _check_params(scenario: Scenario) -> None:
    from cosim.parts import check_parts, law_params, robot_for

    law_params(scenario, robot_for(scenario).n_dof)
    check_parts(scenario)


def check_config(config: Any, schema_path: str | Path) -> dict[str, RunSpec]:
    """Schema first (all problems at once), then the typed scenarios; the runs if all is well."""
    problems = schema_problems(config, schema_path) or results_problems(config)
    if problems:
        raise SweepError(problems)
    return expand(config)


def results_problems(config: dict[str, Any]) -> list[str]:
    """The `results:` folder, before any job: not inside a source folder (the CLI's rule for
    --out, `filerules.source_folder_problem`), and neither it nor a folder above it an
    existing file (a relative path is taken from the working directory, the workflow's)."""
    from filerules import source_folder_problem

    results = config.get("results")
    if not isinstance(results, str):
        return []  # the schema's to say
    problem = source_folder_problem("results", results)
    if problem is not None:
        return [problem.replace("(results results/", "(results=results/")]
    path = Path(results).absolute()
    for folder in (path, *path.parents):
        if folder.exists():
            if not folder.is_dir():
                what = "is a file" if folder == path else f"is under the file {folder}"
                return [f"results {results}: {what}, not a folder; give a folder for the "
                        "workflow's outputs"]
            break
    return []


def load_config(path: str | Path) -> dict[str, Any]:
    import yaml

    with open(path, encoding="utf-8") as fh:
        return yaml.safe_load(fh)


def deep_merge(base: Any, over: Any) -> Any:
    """`over` on top of `base`: mappings merge key by key, anything else is replaced
    (a list given again is the new list, not appended)."""
    if isinstance(base, dict) and isinstance(over, dict):
        out = dict(base)
        for key, value in over.items():
            out[key] = deep_merge(base[key], value) if key in base else value
        return out
    return over


def workflow_config(default: str | Path, configfiles: list[str | Path],
                    overrides: dict[str, Any], schema_path: str | Path) -> dict[str, Any]:
    """The workflow's config: the `default` file, or instead the `configfiles` merged in
    order (a --configfile replaces the default, so a small config does not inherit the
    default studies), then the `--config` `overrides` merged over it, typed per the schema;
    then only the studies that run (`cosim.config_schema.active_studies`: a study set to null
    is switched off, `only_studies` keeps those it names).
    """
    schema = load_schema(schema_path)
    config: Any = {}
    for path in [Path(f) for f in configfiles] or [Path(default)]:
        layer = load_config(path)
        if not isinstance(layer, dict):
            raise SweepError([f"{path}: not a mapping of config keys (got "
                              f"{type(layer).__name__})"])
        config = deep_merge(config, layer)
    config = deep_merge(config, typed(dict(overrides), schema, schema))
    try:
        return active_studies(config)
    except ConfigProblems as exc:
        raise SweepError(exc.problems) from None
