"""The Monte Carlo study's workflow step: one sample simulated, its metrics from memory.

    monte_carlo_sample_step(spec_json, out, log, fmu=...)
    monte_carlo_batch_step(specs_json, outs, logs, fmu=...)   # several, in one process

`spec_json` is `cosim.monte_carlo.MonteCarloStudy.job_spec` as JSON: the sample's scenario
follows from it alone (`cosim.monte_carlo.sample_scenario`). Nothing is recorded: the run is
simulated in memory and `reports.metrics.metrics_from_result` gives the same metrics as
`fxsmc metrics` would from its recording. The output, written atomically, is one JSON object:

    law, params, sample, seed, uncertainty_scale    the sample's identity (params: the
                        label, the set with the law's overrides, e.g. paper-K26, as its folder)
    param_set, param_overrides   the named set and the overrides that change it
    drawn               {name: value} of every draw (plant.perturbation.draw_names)
    perturbation_size   max |u| over the relative draws (plant.perturbation)
    metrics             the `fxsmc metrics` dict of the run (status and reason included)

A diverged sample is a result (status "diverged", its numeric metrics null), not a failed job.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from filerules import append_log as _log
from fxsmc.memory import return_freed_memory


def sample_document(spec: dict, result, sample) -> dict:
    from reports.metrics import metrics_from_result

    # params: the label (the set and the law's overrides, as the folder); param_set: the set
    return {"law": spec["law"], "params": spec.get("label", spec["params"]),
            "param_set": spec["params"],
            "param_overrides": dict(spec.get("param_overrides") or {}),
            "sample": int(spec["sample"]),
            "seed": int(spec["seed"]), "uncertainty_scale": float(spec["uncertainty_scale"]),
            "drawn": dict(sample.drawn), "perturbation_size": float(sample.perturbation_size),
            "metrics": metrics_from_result(result)}


def run_sample(spec: dict, fmu: str | Path | None = None) -> tuple[dict, object]:
    """Simulate one sample; (its JSON document, the RunResult)."""
    from cosim.loop import simulate
    from cosim.monte_carlo import sample_scenario

    scenario, sample = sample_scenario(spec)
    result = simulate(scenario, progress=False,
                      fmu_path=fmu if scenario.via == "fmu" else None)
    return sample_document(spec, result, sample), result


def sample_json(doc: dict) -> str:
    """The document's file text (floats as their shortest round-trip repr)."""
    return json.dumps(doc, indent=1, sort_keys=True, allow_nan=False) + "\n"


def monte_carlo_sample_step(spec_json: str, out: str | Path, log: str | Path,
                            fmu: str | Path | None = None) -> None:
    from filerules import atomic_write_text

    spec = json.loads(spec_json)
    _log(log, f"sample: {spec_json}")
    t0 = time.perf_counter()
    doc, result = run_sample(spec, fmu)
    atomic_write_text(out, sample_json(doc))
    _log(log, f"status: {result.status} {result.reason}".rstrip())
    _log(log, f"steps: {result.t.shape[0]}, simulated in {result.wall_s:.2f} s, total "
              f"{time.perf_counter() - t0:.2f} s -> {out}")


def monte_carlo_batch_step(specs_json: str, outs: list[str], logs: list[str],
                           fmu: str | Path | None = None) -> None:
    """Several samples of one law and set in one process, each file exactly as
    `monte_carlo_sample_step` writes it alone (byte for byte), each with its own log:
    `specs_json` a JSON list of job specs, `outs` and `logs` in the same order."""
    return_freed_memory()
    specs = json.loads(specs_json)
    if not len(specs) == len(outs) == len(logs):
        raise ValueError(f"{len(specs)} samples, {len(outs)} outputs, {len(logs)} logs")
    for spec, out, log in zip(specs, outs, logs, strict=True):
        monte_carlo_sample_step(json.dumps(spec, sort_keys=True), out, log, fmu=fmu)
