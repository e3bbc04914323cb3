"""The workflow's config against its JSON schema, as a user reads it (workflows/config.yaml,
workflows/config.schema.yaml):

    typed(value, node, schema)       --config strings typed as the schema says
    schema_problems(config, schema)  one line per problem, each naming its key path, with the
                                     nearest valid name when a name is wrong (difflib)
    active_studies(config)           the studies that run: a study set to null is switched
                                     off; `only_studies: [a, b]` keeps those named
    nearest(name, choices)           " (did you mean X?)", or "" when nothing is close

A misspelt study name is one problem, not one per key the schema of an ordinary study then
misses: `studies.montecarlo` is reported once, with `studies.monte_carlo` suggested.
"""

from __future__ import annotations

import difflib
import re
from pathlib import Path
from typing import Any


class ConfigProblems(ValueError):
    """Problems of the config, one line each (cosim.sweep.SweepError's base)."""

    def __init__(self, problems: list[str]):
        self.problems = list(problems)
        n = len(self.problems)
        super().__init__(f"{n} problem{'s' if n != 1 else ''} in the configuration:\n  - "
                         + "\n  - ".join(self.problems))


def nearest(name: str, choices, prefix: str = "") -> str:
    """' (did you mean <prefix><choice>?)' for the choice closest to `name` (case aside)."""
    choices = [str(c) for c in choices]
    lower = {c.lower(): c for c in choices}
    hit = difflib.get_close_matches(str(name).lower(), list(lower), n=1, cutoff=0.6)
    return f" (did you mean {prefix}{lower[hit[0]]}?)" if hit else ""


def _resolve(node: dict[str, Any], schema: dict[str, Any]) -> dict[str, Any]:
    """The node with its local references ('#/$defs/<name>') followed and an `allOf`'s
    parts merged (as `studies.fmi_system` is: a study, plus limits)."""
    while "$ref" in node:
        node = schema["$defs"][node["$ref"].rsplit("/", 1)[-1]]
    if "allOf" in node:
        merged: dict[str, Any] = {k: v for k, v in node.items() if k != "allOf"}
        for part in node["allOf"]:
            part = _resolve(part, schema)
            props = {**part.get("properties", {}), **merged.get("properties", {})}
            merged = {**part, **merged, "properties": props}
        node = merged
    return node


def _node_at(schema: dict[str, Any], path) -> dict[str, Any]:
    """The schema node that describes the config value at `path` (keys and list indices)."""
    node = _resolve(schema, schema)
    for key in path:
        if isinstance(key, int):
            node = _resolve(node.get("items", {}), schema)
            continue
        props, extra = node.get("properties", {}), node.get("additionalProperties")
        node = _resolve(props.get(key, extra if isinstance(extra, dict) else {}), schema)
    return node


_INT = re.compile(r"[+-]?\d+")
_TRUE, _FALSE = ("true", "yes", "on"), ("false", "no", "off")
_NULL = ("null", "~")


def typed(value: Any, node: dict[str, Any], schema: dict[str, Any]) -> Any:
    """`value` typed as the schema `node` says. Snakemake parses a nested `--config` value
    as YAML with every scalar a string ("5", "0.2", "true", "null"); this gives them the types
    the schema asks for ("null" where a mapping is expected: None, e.g. a study switched off;
    "a,b" where a list of names is expected: [a, b]). A value that does not convert is left as
    it is, for the schema check to name."""
    node = _resolve(node, schema)
    kind = node.get("type")
    if isinstance(kind, list):  # e.g. [integer, "null"]: an encoder's counts or none
        if isinstance(value, str) and value.strip().lower() in _NULL and "null" in kind:
            return None
        kind = next((k for k in kind if k != "null"), None)
        node = {**node, "type": kind}
    if isinstance(value, dict):
        props, extra = node.get("properties", {}), node.get("additionalProperties")
        return {k: typed(v, props.get(k, extra if isinstance(extra, dict) else {}), schema)
                for k, v in value.items()}
    if isinstance(value, list):
        return [typed(v, node.get("items", {}), schema) for v in value]
    if isinstance(value, str):
        text = value.strip()
        if kind == "object" and text.lower() in _NULL:
            return None
        if kind == "array" and _resolve(node.get("items", {}), schema).get("type") == "string":
            return [part.strip() for part in text.split(",") if part.strip()]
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


def _nested_home(key: str, schema: dict[str, Any]) -> str | None:
    """The top-level mapping that has `key` among its own keys ('duration_s' -> 'defaults')."""
    for top, node in _resolve(schema, schema).get("properties", {}).items():
        if key in _resolve(node, schema).get("properties", {}):
            return top
    return None


def _unknown_keys(err, schema: dict[str, Any], where: str) -> list[str]:
    node = _node_at(schema, list(err.absolute_path))
    known = list(node.get("properties", {}))
    out = []
    for key in sorted(k for k in err.instance if k not in known):
        at = f"{where}.{key}" if where else key
        hint = nearest(key, known)
        home = None if where or hint else _nested_home(key, schema)
        if home:
            hint = (f" (did you mean {home}.{key}? on the command line: --config "
                    f"'{home}={{\"{key}\": {err.instance[key]!r}}}')")
        out.append(f"config {at}: unknown key{hint}; the keys here: {', '.join(known)}")
    return out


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
    special = list(_resolve(schema, schema)["properties"]["studies"].get("properties", {}))
    out: list[str] = []
    for err in sorted(validator.iter_errors(config), key=lambda e: list(map(str, e.path))):
        path = list(err.absolute_path)
        where = ".".join(str(p) for p in path)
        if (len(path) >= 2 and path[0] == "studies" and path[1] not in special
                and nearest(path[1], special)):
            # a misspelt special study would be checked as an ordinary study of runs and
            # miss all its keys: one line for the name instead
            out.append(f"config studies.{path[1]}: not a study of runs (laws, params, ics, "
                       f"scales){nearest(path[1], special, 'studies.')}")
        elif err.validator == "additionalProperties" and isinstance(err.instance, dict):
            out += _unknown_keys(err, schema, where)
        elif err.validator == "enum":
            out.append(f"config {where or '(top level)'}: {err.message}"
                       f"{nearest(err.instance, err.validator_value)}")
        else:
            out.append(f"config {where or '(top level)'}: {err.message}")
    return list(dict.fromkeys(out))


def active_studies(config: dict[str, Any]) -> dict[str, Any]:
    """The config with the studies that run: those not switched off (null), and of those
    only the ones `only_studies` names, when it is given. ConfigProblems for a name in
    `only_studies` that is no study of the config, or when no study is left."""
    if not isinstance(config, dict) or not isinstance(config.get("studies"), dict):
        return config
    studies = config["studies"]
    on = {k: v for k, v in studies.items() if v is not None}
    only = config.get("only_studies")
    problems = []
    if only is not None:
        if not isinstance(only, list) or not all(isinstance(n, str) for n in only):
            problems.append(f"config only_studies: must be a list of study names, got {only!r}")
        else:
            for name in only:
                if name not in studies:
                    problems.append(f"config only_studies: {name!r} is not a study of the "
                                    f"config{nearest(name, studies)}; its studies: "
                                    f"{', '.join(studies)}")
                elif studies[name] is None:
                    problems.append(f"config only_studies: {name!r} is switched off (null)")
            on = {k: v for k, v in on.items() if k in only}
    if not problems and not on:
        problems.append("config studies: every study is switched off (null) or left out by "
                        "only_studies: nothing to run")
    if problems:
        raise ConfigProblems(problems)
    return {**config, "studies": on}
