"""From the workflow's config to the list of runs: studies x laws x sets x ICs x scales.

A config (workflows/config.yaml, schema workflows/config.schema.yaml) has
    defaults:             scenario fields shared by every run (duration_s, step_s, ...)
    gains:                per-law parameter overrides applied to every run of that law
    initial_conditions:   named ICs besides the built-in `paper` and `on-path`:
                          NAME: {offset_rad: [..]}, q0 = p_d(0) + offset
    studies:              NAME: {laws, params, ics, scales, overrides?, ik_branch?}
                          (but `monte_carlo`: samples of uncertain robots, not runs:
                          cosim.monte_carlo, checked here with the rest)
                          overrides: a list of parameter dicts, one variant each
                          ik_branch: the circle's IK branch (default: nearest p(0));
                          a named branch suffixes the IC label, e.g. `paper-front-up`
Each run is identified by its path results/runs/<law>/<params>/<ic>/s<scale>/run.mcap;
<params> is the run label (`RunSpec.run_label`): the parameter set's name (`param_set`),
followed by `-name<value>` for each override that differs from the set (e.g. `paper-beta3`).
Runs that several studies share are simulated once; two studies asking for the same path
with different scenarios is an error.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cosim.monte_carlo import MONTE_CARLO_STUDY, study_problems
from cosim.scenario import Scenario, ScenarioError

BUILTIN_ICS = ("paper", "on-path")


class SweepError(ValueError):
    """A bad sweep configuration; one line per problem, each naming its key path."""

    def __init__(self, problems: list[str]):
        self.problems = list(problems)
        n = len(self.problems)
        super().__init__(f"{n} problem{'s' if n != 1 else ''} in the configuration:\n  - "
                         + "\n  - ".join(self.problems))


def scale_label(s: float) -> str:
    return f"s{float(s):g}"


def _value_label(v: float) -> str:
    return f"{float(v):g}"


@dataclass(frozen=True)
class RunSpec:
    law: str
    run_label: str
    ic: str
    scale: float
    scenario: Scenario
    studies: tuple[str, ...] = field(default=())

    @property
    def key(self) -> str:
        return f"{self.law}/{self.run_label}/{self.ic}/{scale_label(self.scale)}"

    def path(self, results: str | Path = "results") -> Path:
        return Path(results) / "runs" / self.key / "run.mcap"


def _effective(law: str, param_set: str, overrides: dict[str, float]) -> dict[str, float]:
    """The overrides that change the named set (an override equal to the set's value is no
    override: the run is the same run and is simulated once)."""
    from controllers import LAWS, PARAM_SETS, named_params

    if law not in LAWS or param_set not in PARAM_SETS:
        return dict(overrides)  # the scenario check reports the bad name
    base = named_params(law, param_set).as_dict()
    out = {}
    for name, value in overrides.items():
        ref = base.get(name)
        ref = ref[0] if isinstance(ref, tuple) else ref
        if not isinstance(value, int | float) or isinstance(value, bool):
            out[name] = value
        elif ref is None or float(ref) != float(value):
            out[name] = value
    return out


def _override_label(param_set: str, overrides: dict[str, float]) -> str:
    return "-".join([param_set, *(f"{k}{_value_label(overrides[k])}" for k in sorted(overrides))])


def _reference_q0():
    from plant.trajectory import paper_reference

    return paper_reference().on_path_initial_state()


def expand(config: dict[str, Any]) -> dict[str, RunSpec]:
    """All runs of the config, keyed by `RunSpec.key` (ordered as the studies list them)."""
    problems: list[str] = []
    defaults = dict(config.get("defaults", {}))
    gains = config.get("gains", {}) or {}
    ics = config.get("initial_conditions", {}) or {}
    for name in ics:
        if name in BUILTIN_ICS:
            problems.append(f"initial_conditions.{name}: '{name}' is built in; pick another name")
    q_ref = None
    runs: dict[str, RunSpec] = {}
    for study, spec in (config.get("studies") or {}).items():
        if study == MONTE_CARLO_STUDY:
            continue
        variants = spec.get("overrides") or [{}]
        for law in spec["laws"]:
            for param_set in spec["params"]:
                for variant_i, variant in enumerate(variants):
                    overrides = _effective(law, param_set, {**(gains.get(law) or {}), **variant})
                    for ic in spec["ics"]:
                        for scale in spec["scales"]:
                            where = (f"studies.{study}" + (f".overrides[{variant_i}]"
                                     if spec.get("overrides") else ""))
                            kw = dict(defaults, law=law, params=param_set,
                                      param_overrides=overrides,
                                      uncertainty_scale=float(scale))
                            branch = spec.get("ik_branch", "nearest")
                            if branch != "nearest":
                                kw["ik_branch"] = branch
                            if ic in BUILTIN_ICS:
                                kw["ic"] = ic
                            elif ic in ics:
                                if q_ref is None:
                                    q_ref = _reference_q0()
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
                                problems += exc.problems
                                continue
                            except ValueError as exc:
                                problems.append(f"{where}: {exc}")
                                continue
                            label = _override_label(param_set, overrides)
                            ic_label = ic if branch == "nearest" else f"{ic}-{branch}"
                            rs = RunSpec(law, label, ic_label, float(scale), scenario, (study,))
                            old = runs.get(rs.key)
                            if old is None:
                                runs[rs.key] = rs
                            elif old.scenario != scenario:
                                problems.append(f"{where}: run {rs.key} is also defined by "
                                                f"{', '.join(old.studies)} with another scenario")
                            else:
                                runs[rs.key] = RunSpec(old.law, old.run_label, old.ic,
                                                       old.scale, old.scenario,
                                                       old.studies + (study,))
    problems += study_problems(config)
    if problems:
        raise SweepError(sorted(set(problems), key=problems.index))
    return runs


def _check_params(scenario: Scenario) -> None:
    from cosim.parts import law_params, robot_for

    law_params(scenario, robot_for(scenario).n_dof)


def load_schema(schema_path: str | Path) -> dict[str, Any]:
    """The config schema with its law and parameter-set enums set from the registry
    (controllers.params.LAWS, PARAM_SETS): the YAML file names no law."""
    import yaml

    from controllers.params import LAWS, PARAM_SETS

    schema = yaml.safe_load(Path(schema_path).read_text(encoding="utf-8"))
    schema["$defs"]["law"]["enum"] = list(LAWS)
    schema["$defs"]["param_set"]["enum"] = list(PARAM_SETS)
    return schema


def schema_problems(config: Any, schema_path: str | Path) -> list[str]:
    """Every JSON-schema violation of the config, one message each, with its key path."""
    import jsonschema

    schema = load_schema(schema_path)
    validator = jsonschema.Draft202012Validator(schema)
    out = []
    for err in sorted(validator.iter_errors(config), key=lambda e: list(map(str, e.path))):
        where = ".".join(str(p) for p in err.absolute_path) or "(top level)"
        out.append(f"config {where}: {err.message}")
    return out


def check_config(config: Any, schema_path: str | Path) -> dict[str, RunSpec]:
    """Schema first (all problems at once), then the typed scenarios; the runs if all is well."""
    problems = schema_problems(config, schema_path)
    if problems:
        raise SweepError(problems)
    return expand(config)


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


_INT = re.compile(r"[+-]?\d+")
_TRUE, _FALSE = ("true", "yes", "on"), ("false", "no", "off")


def typed(value: Any, node: dict[str, Any], schema: dict[str, Any]) -> Any:
    """`value` typed as the schema `node` says. Snakemake parses a nested `--config` value
    as YAML with every scalar a string ("5", "0.2", "true"); this gives them the types the
    schema asks for. A value that does not convert is left as it is, for the schema check
    to name."""
    while "$ref" in node:  # only local references: '#/$defs/<name>'
        node = schema["$defs"][node["$ref"].rsplit("/", 1)[-1]]
    kind = node.get("type")
    if isinstance(value, dict):
        props, extra = node.get("properties", {}), node.get("additionalProperties")
        return {k: typed(v, props.get(k, extra if isinstance(extra, dict) else {}), schema)
                for k, v in value.items()}
    if isinstance(value, list):
        return [typed(v, node.get("items", {}), schema) for v in value]
    if isinstance(value, str):
        text = value.strip()
        if kind == "integer" and _INT.fullmatch(text):
            return int(text)
        if kind == "number":
            try:
                return int(text) if _INT.fullmatch(text) else float(text)
            except ValueError:
                return value
        if kind == "boolean" and text.lower() in _TRUE + _FALSE:
            return text.lower() in _TRUE
    elif kind == "string" and isinstance(value, int | float) and not isinstance(value, bool):
        return str(value)  # a top-level `--config results=5` arrives as the number 5
    return value


def workflow_config(default: str | Path, configfiles: list[str | Path],
                    overrides: dict[str, Any], schema_path: str | Path) -> dict[str, Any]:
    """The workflow's config: the `default` file, or instead the `configfiles` merged in
    order (a --configfile replaces the default, so a small config does not inherit the
    default studies), then the `--config` `overrides` merged over it, typed per the schema.
    """
    schema = load_schema(schema_path)
    config: Any = {}
    for path in [Path(f) for f in configfiles] or [Path(default)]:
        layer = load_config(path)
        if not isinstance(layer, dict):
            raise SweepError([f"{path}: not a mapping of config keys (got "
                              f"{type(layer).__name__})"])
        config = deep_merge(config, layer)
    return deep_merge(config, typed(dict(overrides), schema, schema))
