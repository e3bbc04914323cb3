"""The `implementation` study: one axis at a time around the paper case (issue 23).

A study with `axes` (workflows/config.yaml, `studies.implementation`) varies one effect of a
real controller at a time, every other field at the study's centre (`defaults` + the study's
law, set, initial condition and scale):

    axes:
      step_s: [0.0005, 0.001, 0.002, 0.005]     # the controller period h (s), the plant's
                                                # substep held at the study's `substep_s`
      delay_steps: [0, 1, 2, 5]                 # measurement-to-torque delay d (steps)
      noise: [[0, 0], [1.0e-5, 1.0e-3], ...]    # (sigma_q rad, sigma_dq rad/s)
      encoder_counts: [null, 1048576, ...]      # counts per revolution N (null: no encoder)

    axis_points(spec, defaults) -> [AxisPoint(axis, value, fields), ...]

A point's `fields` are the scenario fields it sets; the sweep names its run as any run with
effects on (`cosim.sweep`, `cosim.labels.effects_label`: the set's label followed by each
effect, `paper-step_s0.0005-substep_s0.0001`, `paper-delay_steps1`,
`paper-noise_q1e-05-noise_dq0.001`, `paper-encoder_counts4096`), so its recording lands in
results/runs/<law>/<set>-<effects>/<ic>/s<scale>/. A point that sets nothing the centre
does not already have (d = 0, no noise, no encoder, and the h of `defaults` whose substep
already is the held one) is the centre itself: no fields, the same run (and path) as the
paper case, so the centre is simulated once, not once per axis. A study without `axes`
has one point, the centre. The study's `substep_s` is the substep held on the step_s axis
(not set on its other runs, so that their centre stays the defaults' run).

`params_by_law: {Law: [sets]}` gives a law its own list of sets in place of `params` (the
study runs the baselines with `paper` only: their `equal-gain` set is their paper set).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

IMPLEMENTATION_STUDY = "implementation"
# The axes in the report's order: name -> (the scenario fields of a value, the x label)
AXES = ("step_s", "delay_steps", "noise", "encoder_counts")
REL_TOL = 1e-9  # h a multiple of the substep (the scenario's own rule, EFFECTS_SPEC)


@dataclass(frozen=True)
class AxisPoint:
    """One value of one axis: `value` is the axis' x (h in s, d, (sigma_q rad, sigma_dq
    rad/s), N; None for "no encoder"), `fields` the scenario fields it sets (empty: the
    centre)."""

    axis: str
    value: float | None
    fields: dict[str, Any] = field(default_factory=dict)

    @property
    def is_centre(self) -> bool:
        return not self.fields


def _step_point(h: float, spec: dict, defaults: dict) -> AxisPoint:
    from plant.trajectory import PAPER_STEP_S

    h = float(h)
    sub = spec.get("substep_s")
    d_step = float(defaults.get("step_s", PAPER_STEP_S))
    d_sub = d_step / int(defaults.get("substeps", 10))
    same_h = math.isclose(h, d_step, rel_tol=REL_TOL, abs_tol=0.0)
    if same_h and (sub is None or math.isclose(float(sub), d_sub, rel_tol=REL_TOL)):
        return AxisPoint("step_s", h)
    fields: dict[str, Any] = {"step_s": h}
    if sub is not None:
        fields["substep_s"] = float(sub)
    return AxisPoint("step_s", h, fields)


def _noise_point(value) -> AxisPoint:
    sq, sdq = (float(v) for v in value)
    fields = {k: v for k, v in (("noise_q", sq), ("noise_dq", sdq)) if v != 0.0}
    return AxisPoint("noise", (sq, sdq), fields)


def axis_points(spec: dict[str, Any], defaults: dict[str, Any]) -> list[AxisPoint]:
    """The study's points, axis by axis in `AXES` order then the config's value order;
    one centre point for a study without `axes`. Values are not checked here: the
    scenario built from a point names a bad one (with its key path)."""
    axes = spec.get("axes") or {}
    if not axes:
        return [AxisPoint("", None)]
    out = []
    for axis in [a for a in AXES if a in axes] + [a for a in axes if a not in AXES]:
        for value in axes[axis]:
            if axis == "step_s":
                out.append(_step_point(value, spec, defaults))
            elif axis == "noise":
                out.append(_noise_point(value))
            elif axis == "delay_steps":
                out.append(AxisPoint(axis, value, {"delay_steps": value} if value else {}))
            elif axis == "encoder_counts":
                out.append(AxisPoint(axis, value, {} if value is None else
                                     {"encoder_counts": value}))
            else:  # the schema names it; kept so that the scenario check sees the key
                out.append(AxisPoint(axis, value, {axis: value}))
    return out


def study_sets(spec: dict[str, Any], law: str) -> list[str]:
    """The parameter sets a study runs for `law`: `params_by_law[law]` when given, else
    `params`."""
    return list((spec.get("params_by_law") or {}).get(law) or spec["params"])


def study_laws(spec: dict[str, Any]) -> list[str]:
    """The study's laws: `laws`, then any law only `params_by_law` names."""
    laws = list(spec["laws"])
    return laws + [law for law in (spec.get("params_by_law") or {}) if law not in laws]


def study_rows(runs: dict, results: str, study: str = IMPLEMENTATION_STUDY) -> list[dict]:
    """The study's runs for its table step, one entry per (run, axis) (the centre once per
    axis): {"metrics": <results>/runs/<key>/metrics.json, "law", "set" (the named set),
    "params" (the run's label), "axis", "value"}. `runs`: `cosim.sweep.expand`'s RunSpecs."""
    out = []
    for r in runs.values():
        for name, axis, value in r.axes:
            if name == study:
                out.append({"metrics": str(r.path(results).with_name("metrics.json")),
                            "law": r.law, "set": r.scenario.params, "params": r.run_label,
                            "axis": axis, "value": list(value) if isinstance(value, tuple)
                            else value, "plant": r.scenario.plant})
    return out


REFERENCE_PLANT = "reference"
FMI_SYSTEM_STUDY = "fmi_system"


def reference_delay_cases(runs: dict, results: str, study: str = IMPLEMENTATION_STUDY,
                          system_study: str = FMI_SYSTEM_STUDY) -> dict[str, dict]:
    """The study's d = 1 run beside the FMI system's Jacobi run on one plant (issue 23).

    The Jacobi master (`ssp-jacobi`, results/system/<law>/<label>/) and our master on its
    plant (`master`, the RK4 reference plant) run the paper case; the study's d = 0 and
    d = 1 runs are on the study's plant (PyBullet by default). For each law and set whose
    d = 0 run on the delay axis is also a case of `system_study`, with a d = 1 run beside
    it: '<law>/<label>' -> {"law", "set", "d0", "d1", "jacobi": metrics files of the three
    runs on the reference plant, "scenario": the d = 1 run's scenario on that plant (to
    run, into "d1": results/system/<law>/<label>/master-delay_steps1.mcap), or None when
    the study already runs on it (then d0 and d1 are its own runs: nothing runs twice)}.
    `runs`: `cosim.sweep.expand`'s RunSpecs."""
    import json
    from dataclasses import replace

    def key(law, scenario):  # a scenario holds a dict: not hashable itself
        return law, json.dumps(scenario.to_dict(), sort_keys=True)

    centres, delayed = {}, []
    for r in runs.values():
        for name, axis, value in r.axes:
            if name == study and axis == "delay_steps" and value == 0 \
                    and system_study in r.studies:
                centres[key(r.law, r.scenario)] = r
            elif name == study and axis == "delay_steps" and value == 1:
                delayed.append(r)
    out = {}
    for r1 in delayed:
        centre = centres.get(key(r1.law, replace(r1.scenario, delay_steps=0)))
        if centre is None:
            continue
        case = f"{centre.law}/{centre.run_label}"
        system = Path(results) / "system" / case
        own = centre.scenario.plant == REFERENCE_PLANT
        out[case] = {
            "law": centre.law, "set": centre.scenario.params,
            "d0": str(centre.path(results).with_name("metrics.json") if own
                      else system / "master.metrics.json"),
            "d1": str(r1.path(results).with_name("metrics.json") if own
                      else system / "master-delay_steps1.metrics.json"),
            "jacobi": str(system / "ssp-jacobi.metrics.json"),
            "scenario": None if own else replace(r1.scenario,
                                                 plant=REFERENCE_PLANT).to_dict()}
    return out
