"""The paper's closed loop as a system (Reference.fmu -> law FMU <-> Plant.fmu) vs our master.

Three ways to run the same file:
- the system FMU under fmpy.simulate_fmu (fmpy's container binary schedules the FMUs);
- the .ssp with schedule="ordered" (the SSD's connection order, fmpy's FMU2Slave): the
  same schedule, so the same series bit for bit (same binaries, same calls, same t_k);
- the .ssp under fmpy's simulate_ssp (Jacobi: every connection one step late, all 0.0
  before the first step), which is not our master's schedule.

Our master (`fxsmc run --plant reference --via fmu`) agrees with the ordered schedules to
about 1e-12 in torque for the first second (the plant FMU and the RK4 reference plant agree
to 1e-9 open loop); after that the laws' switching terms amplify rounding, so the series
are compared through the Table 4 metrics (within 2 %), as the issue asks.

Default suite: one 2 s case (FxNTSMC, paper; metrics over [0.5, 2] s). `-m slow`: every law
and set, 20 s, Table 4's window.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from controllers import LAWS, PARAM_SETS
from cosim.loop import simulate, write_run
from cosim.scenario import Scenario
from cosim.system_build import build_system
from cosim.system_run import (
    readback_ssp,
    readback_system_fmu,
    run_result,
    run_ssp,
    run_ssp_ordered,
    run_system_fmu,
)
from reports.metrics import TABLE4_WINDOW_S, metrics_from_mcap
from reports.system_report import worst_difference

TOL = 0.02


def _metrics(result, path, window):
    write_run(result, path)
    return metrics_from_mcap(path, window_s=window)


@pytest.fixture(scope="module")
def parts(tmp_path_factory) -> dict[str, Path]:
    """Plant.fmu and Reference.fmu built once (`fxsmc fmu build --component`), for every
    system of this module (each build_system would otherwise compile both again)."""
    from cosim.system_build import component_fmu

    d = tmp_path_factory.mktemp("parts")
    return {"plant_fmu": component_fmu("plant", d),
            "reference_fmu": component_fmu("reference", d)}


def compare_case(law: str, params: str, tmp, parts, *, duration: float, window,
                 jacobi: bool):
    """Metrics of our master, the system FMU, the ordered .ssp (and fmpy's Jacobi .ssp)."""
    sc = Scenario(law=law, params=params, plant="reference", via="fmu", duration_s=duration)
    ssp, fmu = build_system(sc, tmp / "system", **parts)
    runs = {"fmu": run_system_fmu(fmu), "ordered": run_ssp_ordered(ssp)}
    if jacobi:
        runs["jacobi"] = run_ssp(ssp)
    out = {"master": _metrics(simulate(sc, progress=False), tmp / "master.mcap", window)}
    for name, run in runs.items():
        assert run.t[-1] == pytest.approx(duration, abs=1e-12), name   # reaches the stop time
        out[name] = _metrics(run_result(run, sc, 3), tmp / f"{name}.mcap", window)
    return out, runs


@pytest.fixture(scope="module")
def short_case(tmp_path_factory, parts):
    return compare_case("FxNTSMC", "paper", tmp_path_factory.mktemp("loop"), parts,
                        duration=2.0,
                        window=(0.5, 2.0), jacobi=True)


def test_system_fmu_is_the_ordered_ssp_run_bit_for_bit(short_case):
    _, runs = short_case
    f, s = runs["fmu"], runs["ordered"]
    assert np.array_equal(f.t, s.t)
    assert set(s.values) <= set(f.values)
    for name, series in s.values.items():
        assert np.array_equal(f.values[name], series), name


def test_short_paper_case_metrics_within_2_percent_of_our_master(short_case):
    metrics, _ = short_case
    for name in ("fmu", "ordered"):
        worst, diff = worst_difference(metrics["master"], metrics[name])
        assert diff <= TOL, f"{name}: {worst} differs by {diff:.2%}"
    assert metrics["master"]["status"] == "completed"


def test_system_fmu_follows_our_master_step_for_step_until_switching_amplifies(tmp_path,
                                                                             parts):
    """0.5 s: the torque series of the system FMU and of our master agree to 1e-9 N m
    (measured: about 1e-12); fmpy's Jacobi run does not (one step late)."""
    sc = Scenario(law="NFTSMC1", params="paper", plant="reference", via="fmu", duration_s=0.5)
    ssp, fmu = build_system(sc, tmp_path, **parts)
    master = simulate(sc, progress=False).signals["tau"]
    f = run_system_fmu(fmu)
    tau = np.column_stack([f.values[f"law.tau[{i}]"] for i in (1, 2, 3)])[:-1]
    assert np.max(np.abs(tau - master)) <= 1e-9
    j = run_ssp(ssp)
    tau_j = np.column_stack([j.values[f"law.tau[{i}]"] for i in (1, 2, 3)])
    # the Jacobi row at t_{k+1} is the law's output after its step from the inputs of t_k
    assert np.max(np.abs(tau_j[:-1] - master[1:])) > 1e-6


def test_every_bound_parameter_of_a_non_default_scenario_takes_effect(tmp_path, parts):
    sc = Scenario(law="FxNTSMC", params="equal-gain", param_overrides={"beta": 3.0},
                  uncertainty_scale=0.3, disturbance_scale=0.5, substeps=7, ic="custom",
                  q0_rad=(-1.5, -0.9, -0.6), plant="reference", via="fmu", duration_s=0.02)
    ssp, fmu = build_system(sc, tmp_path, **parts)
    for got in (readback_ssp(ssp), readback_system_fmu(fmu)):
        assert {"law.beta", "law.uncertainty_scale", "plant.disturbance_scale",
                "plant.substeps", "plant.q0[1]", "reference.q0[1]", "reference.ik_branch"
                } <= set(got)
        for name, (bound, read) in got.items():
            assert read == bound, name
    got = readback_ssp(ssp)
    assert got["law.beta"][0] == 3.0 and got["plant.q0[3]"][0] == -0.6
    assert got["plant.substeps"][0] == 7 and got["plant.disturbance_scale"][0] == 0.5
    # the runs start from the bound state: the plant's q at t0 is q0
    f = run_system_fmu(fmu)
    assert [f.values[f"plant.q[{i}]"][0] for i in (1, 2, 3)] == [-1.5, -0.9, -0.6]


@pytest.mark.slow
@pytest.mark.parametrize("params", PARAM_SETS)
@pytest.mark.parametrize("law", LAWS)
def test_paper_case_20s_table4_metrics_within_2_percent(law, params, tmp_path, parts):
    metrics, _ = compare_case(law, params, tmp_path, parts, duration=20.0, window=TABLE4_WINDOW_S,
                              jacobi=False)
    every, rmse = readme_bounds()
    for name in ("fmu", "ordered"):
        worst, diff = worst_difference(metrics["master"], metrics[name])
        assert diff <= TOL, f"{law}/{params} {name}: {worst} by {diff:.2%}"
        # the README's stated bounds, which a user reads instead of this test
        assert diff <= every, f"{law}/{params} {name}: {worst} by {diff:.3%} > README's {every:.2%}"
        def rmse_only(m):
            return {k: v for k, v in m.items() if k.startswith("rmse_")}

        worst, diff = worst_difference(rmse_only(metrics["master"]), rmse_only(metrics[name]))
        assert diff <= rmse, f"{law}/{params} {name}: {worst} by {diff:.4%} > README's {rmse:.3%}"


def readme_bounds() -> tuple[float, float]:
    """The two bounds the README states for the system FMU against our master (fractions):
    every metric of `fxsmc metrics`, and every Table 4 RMSE."""
    import re

    text = " ".join((Path(__file__).parents[1] / "README.md").read_text().split())
    m = re.search(r"to within ([0-9.]+) % on every metric of `fxsmc metrics` and within "
                  r"([0-9.]+) % on every Table 4 RMSE", text)
    assert m, "README.md no longer states the system FMU's bounds in the form this test reads"
    return float(m[1]) / 100, float(m[2]) / 100


def test_the_readme_states_the_bounds_the_20s_test_holds():
    every, rmse = readme_bounds()
    assert 0 < rmse < every <= TOL


def test_system_fmu_runs_in_fmpys_command_line_without_our_python_and_links_no_libpython(
        tmp_path, parts):
    """`fmpy validate` passes; `fmpy simulate` of the system FMU runs in a process whose
    PATH has no Python and where no package of this project (nor casadi, pinocchio, ...)
    imports; ldd of the container binary and of every nested FMU binary shows no
    libpython."""
    import subprocess
    import zipfile

    from tests.fmu_host import support

    sc = Scenario(law="FxNTSMC", params="paper", plant="reference", via="fmu", duration_s=0.2)
    _, fmu = build_system(sc, tmp_path / "system", **parts)
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(tmp_path / "unz")
        libs = [n for n in zf.namelist() if n.endswith(".so")]
    # the container's own binary, then Reference.so, FxNTSMC.so, Plant.so inside it
    assert "binaries/linux64/container_fmu.so" in libs and len(libs) == 4, libs
    for lib in libs:
        ldd = subprocess.run(["ldd", str(tmp_path / "unz" / lib)], capture_output=True,
                             text=True, check=True).stdout
        assert "python" not in ldd.lower(), (lib, ldd)
    import sys

    proc = subprocess.run([str(Path(sys.executable).parent / "fmpy"), "validate", str(fmu)],
                          capture_output=True, text=True)
    assert proc.returncode == 0 and "No problems found" in proc.stdout, proc.stdout
    header, rows = support.fmpy_simulate_isolated(fmu, tmp_path, stop_time=0.2)
    assert rows[-1, 0] == pytest.approx(0.2)
    # the same values as fmpy's simulate_fmu in this process, at the rows both have
    ours = run_system_fmu(fmu)
    col = header.index("plant.q[2]")
    at = np.searchsorted(ours.t, rows[:, 0] - 1e-12)
    assert np.allclose(ours.t[at], rows[:, 0], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(rows[:, col], ours.values["plant.q[2]"][at])


SYSTEM_HOST_C = r"""
/* The system FMU in a plain C host: no inputs, its resource location, outputs per step. */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment e, fmi2String n, fmi2Status s, fmi2String c,
                   fmi2String m, ...) {
    va_list ap; (void)e; fprintf(stderr, "[%s] %s (%d): ", c, n, (int)s);
    va_start(ap, m); vfprintf(stderr, m, ap); va_end(ap); fputc('\n', stderr);
}
#define SYM(T, name) T* name = (T*)dlsym(lib, #name); if (!name) return 2;
#define OK(call) if ((call) > fmi2Warning) { fprintf(stderr, "%s failed\n", #call); return 3; }
int main(int argc, char** argv) {  /* LIB GUID RESOURCES STEPS H STOP VR... */
    void* lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    int steps = atoi(argv[4]), nv = argc - 7, k, i;
    double h = atof(argv[5]), stop = atof(argv[6]);
    fmi2ValueReference* vr = calloc((size_t)nv, sizeof *vr);
    fmi2Real* y = calloc((size_t)nv, sizeof *y);
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c;
    if (!lib) { fprintf(stderr, "%s\n", dlerror()); return 2; }
    SYM(fmi2InstantiateTYPE, fmi2Instantiate) SYM(fmi2SetupExperimentTYPE, fmi2SetupExperiment)
    SYM(fmi2EnterInitializationModeTYPE, fmi2EnterInitializationMode)
    SYM(fmi2ExitInitializationModeTYPE, fmi2ExitInitializationMode)
    SYM(fmi2GetRealTYPE, fmi2GetReal) SYM(fmi2DoStepTYPE, fmi2DoStep)
    SYM(fmi2TerminateTYPE, fmi2Terminate) SYM(fmi2FreeInstanceTYPE, fmi2FreeInstance)
    for (i = 0; i < nv; i++) vr[i] = (fmi2ValueReference)atoi(argv[7 + i]);
    c = fmi2Instantiate("system", fmi2CoSimulation, argv[2], argv[3], &cb, fmi2False, fmi2False);
    if (!c) return 3;
    OK(fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2True, stop));
    OK(fmi2EnterInitializationMode(c));
    OK(fmi2ExitInitializationMode(c));
    for (k = 0; k <= steps; k++) {
        OK(fmi2GetReal(c, vr, (size_t)nv, y));
        for (i = 0; i < nv; i++) printf(i ? " %.17g" : "%.17g", y[i]);
        printf("\n");
        if (k < steps) OK(fmi2DoStep(c, k * h, h, fmi2True));
    }
    OK(fmi2Terminate(c));
    fmi2FreeInstance(c);
    return 0;
}
"""


def test_system_fmu_runs_in_a_plain_c_host_as_in_fmpy(tmp_path, parts):
    """The README's C-host recipe: dlopen the container binary, instantiate with the
    unzipped resources' file URI, no inputs; the outputs equal fmpy's run bit for bit."""
    import shutil
    import subprocess
    import zipfile

    from fmpy import read_model_description

    sc = Scenario(law="NFTSMC2", params="paper", plant="reference", via="fmu", duration_s=0.3)
    _, fmu = build_system(sc, tmp_path / "system", **parts)
    unz = tmp_path / "unz"
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(unz)
    md = read_model_description(str(fmu))
    outputs = [v for v in md.modelVariables if v.causality == "output"]
    headers = Path(__import__("fmpy").__file__).parent / "c-code"
    host = tmp_path / "system_host"
    (tmp_path / "host.c").write_text(SYSTEM_HOST_C)
    cc = shutil.which("gcc") or shutil.which("cc")
    subprocess.run([cc, "-std=c99", "-O2", "-Wall", "-Werror", "-I", str(headers), "-o",
                    str(host), str(tmp_path / "host.c"), "-ldl"], check=True)
    steps = 300
    r = subprocess.run([str(host), str(unz / "binaries/linux64/container_fmu.so"), md.guid,
                        (unz / "resources").as_uri(), str(steps), "0.001", "0.3",
                        *[str(v.valueReference) for v in outputs]],
                       capture_output=True, text=True, env={"PATH": "/nonexistent"})
    assert r.returncode == 0, r.stderr[-2000:]
    rows = np.array([[float(x) for x in ln.split()] for ln in r.stdout.splitlines()])
    ours = run_system_fmu(fmu)
    assert rows.shape == (steps + 1, len(outputs))
    for j, v in enumerate(outputs):
        np.testing.assert_array_equal(rows[:, j], ours.values[v.name], err_msg=v.name)


def test_bench_rows_give_each_system_run_its_cost_relative_to_our_master():
    from fxsmc.bench import system_table

    res = {"run_reference_s": 20.0, "system_fmu_s": 5.0, "system_ssp_s": 8.0,
           "system_ssp_jacobi_s": 30.0}
    lines = system_table(res)
    assert len(lines) == 5
    assert lines[2].split()[-2:] == ["5.000", "0.25"] and lines[4].split()[-1] == "1.50"
    assert system_table({}) == []
