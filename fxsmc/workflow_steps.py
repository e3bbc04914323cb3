"""Workflow steps that simulate (called by workflows/scripts/*.py, one function per rule).

Each step writes its outputs atomically and its messages to the rule's log file.
A run that diverges is not a failed job: its recording is written with the status and
reason in the metadata, so the sweep goes on and the report lists it.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

from cosim.scenario import Scenario
from filerules import append_log as _log
from fxsmc.memory import return_freed_memory


def _shown(path: str | Path | None) -> str:
    """A path for a log line: relative to the working directory (the workflow's) when it is
    under it, so that logs read the same on every machine and in every checkout."""
    if path is None:
        return "-"
    p = os.path.abspath(path)
    here = os.getcwd()
    return os.path.relpath(p, here) if p.startswith(here + os.sep) else str(path)


def simulate_step(scenario_json: str, out: str | Path, log: str | Path,
                  fmu: str | Path | None = None, encoding: str = "ros1",
                  metrics: str | Path | None = None) -> None:
    """Simulate, record to `out`, and (if given) write the run's metrics to `metrics` from
    memory: the file `reports.pipeline.metrics_step` makes from the recording, bit for bit."""
    from cosim.loop import run_scenario

    scenario = Scenario.from_dict(json.loads(scenario_json))
    _log(log, f"scenario: {scenario_json}")
    if scenario.via == "fmu":
        _log(log, f"controller: {_shown(fmu)}")
    t0 = time.perf_counter()
    result = run_scenario(scenario, out, progress=False,
                          fmu_path=fmu if scenario.via == "fmu" else None, encoding=encoding)
    _log(log, f"status: {result.status} {result.reason}".rstrip())
    _log(log, f"steps: {result.t.shape[0]}, simulated in {result.wall_s:.2f} s, "
              f"total {time.perf_counter() - t0:.2f} s -> {_shown(out)} ({encoding})")
    if metrics is not None:
        from reports.metrics import write_result_metrics

        write_result_metrics(result, metrics, log, shown=_shown(metrics))


def simulate_batch_step(runs_json: str, encoding: str = "ros1",
                        fmus: dict[str, str] | None = None) -> None:
    """Several runs in one process, one after the other, each exactly as `simulate_step`
    makes it alone (the same recording and metrics.json, byte for byte; its own log).

    `runs_json`: a JSON list of {"scenario": <Scenario.to_dict()>, "mcap", "metrics", "log"}
    (paths); `fmus`: law -> its FMU, for the runs `via: fmu`. The process, the imports and
    the first calls are paid once per batch instead of once per run."""
    fmus = fmus or {}
    return_freed_memory()
    for run in json.loads(runs_json):
        scenario = run["scenario"]
        simulate_step(json.dumps(scenario, sort_keys=True), run["mcap"], run["log"],
                      fmu=fmus.get(scenario["law"]), encoding=encoding,
                      metrics=run["metrics"])


def urdf_step(out: str | Path, log: str | Path) -> None:
    from plant.robot import TABLE2_ARM
    from plant.urdf import write_urdf_file

    write_urdf_file(TABLE2_ARM, out)
    _log(log, f"wrote {out} (Table 2 arm, {TABLE2_ARM.n_dof} joints)")


def fmu_build_step(law: str, urdf: str | Path, out: str | Path, log: str | Path,
                   fmi_version: int = 2) -> None:
    """The law's FMU (FMI 2.0 or 3.0) for the URDF, with the `paper` set as start values (a
    run sets all of its parameters anyway)."""
    from fmus.build import build_fmu

    t0 = time.perf_counter()
    build_fmu(law, Path(urdf).read_text(encoding="utf-8"), out, params="paper",
              fmi_version=fmi_version)
    _log(log, f"built {out} (FMI {fmi_version}.0) in {time.perf_counter() - t0:.1f} s")


def fmu_validate_step(fmu: str | Path, out: str | Path, log: str | Path) -> None:
    """fmpy's validation plus our own checks; a problem fails the job (and every run)."""
    from filerules import atomic_write_text
    from fmus.validate import check_fmu

    report = check_fmu(fmu)
    _log(log, report.text())
    if not report.ok:
        raise RuntimeError(f"{fmu} failed validation:\n" + "\n".join(report.problems))
    atomic_write_text(out, report.text() + "\n")
