"""The label of a parameter set with overrides: what names a run's folder, a Monte Carlo
sample's folder, their rows in the tables and the figures' titles.

    effective_overrides(law, "paper", {"K2": 6.0})  -> {"K2": 6.0}   (those that change the set)
    set_label("paper", {"K2": 6.0})                 -> "paper-K26"
    set_label("paper", {})                          -> "paper"       (the set's own name)
    overrides_text({"K2": 6.0, "beta": 3.0})        -> "K2 = 6, beta = 3"
    effects_label({"delay_steps": 2, "noise_q": 1e-05})  -> "-delay_steps2-noise_q1e-05"

A label is the set's name followed by `-<name><value>` for each override that changes the
set, in name order (values as `%g`). The paper's sets without overrides keep their own names,
so their paths are those of the sets; a variation gets a folder of its own and never
overwrites them, and going back to the set's values finds the set's results again.
"""

from __future__ import annotations


def _value_label(v: float) -> str:
    return f"{float(v):g}"


def effective_overrides(law: str, param_set: str, overrides: dict) -> dict:
    """The overrides that change the named set (an override equal to the set's value is no
    override: the run is the same run and is simulated once). Unknown laws, sets or
    parameter names pass through unchanged, for the scenario's checks to name."""
    from controllers import LAWS, PARAM_SETS, named_params

    overrides = dict(overrides or {})
    if law not in LAWS or param_set not in PARAM_SETS:
        return overrides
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


def set_label(param_set: str, overrides: dict) -> str:
    """`param_set`, then `<name><value>` per override in name order, joined by '-'."""
    return "-".join([param_set, *(f"{k}{_value_label(overrides[k])}" for k in sorted(overrides))])


def effects_label(effects: dict) -> str:
    """The implementation effects that are on (cosim.scenario.EFFECT_DEFAULTS; and a
    study's own step_s), in the order given, as `-<field><value>` each: appended to a run's
    label so that every effect has a folder of its own; "" when none is on (today's paths).
    Integers are written whole (a seed of 2^63 - 1 keeps its digits), floats as `%g`."""
    return "".join(f"-{k}{v if isinstance(v, int) else _value_label(v)}"
                   for k, v in effects.items())


def overrides_text(overrides: dict) -> str:
    """The overrides as a reader would write them: 'K2 = 6, beta = 3' (name order)."""
    return ", ".join(f"{k} = {_value_label(overrides[k])}" for k in sorted(overrides))
