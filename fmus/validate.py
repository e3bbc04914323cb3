"""Checks of a built FMU: fmpy's validation plus what an importing tool relies on.

    report = check_fmu("results/fmus/FxNTSMC.fmu")
    report.ok, report.problems, print(report.text())

Checks (each reported as passed or with its problems):
    fmpy validation     fmpy.validation.validate_fmu: schema, names, structure, units
    interface           FMI 2.0 or 3.0, co-simulation, needsExecutionTool false, state
                        capabilities
    binary              binaries/<platform>/<id> present
    no Python needed    on Linux `ldd` shows no libpython, and the binary leaves no symbol
                        of the Python C API (Py*, _Py*) for its host to provide (`nm -D`)
    sources             every <SourceFiles> entry is in sources/
    parameters          (fxsmc FMUs) the start values obey the law's rules
    smoke run           instantiate, initialise with the start values, 100 steps of the
                        default step with finite outputs, get/set and serialized FMU state
                        reproduce the outputs, reset, free; twice, to exercise reloading
    refuses bad input   (fxsmc FMUs) an invalid parameter fails exitInitializationMode
                        with a logged message; a non-finite input fails fmi2DoStep (laws:
                        a value their rules refuse; plant, reference: a non-finite one)
    run (FMI 3.0)       a non-finite parameter refused at fmi3ExitInitializationMode with a
                        message naming it; after fmi3Reset, 100 steps with the start values
                        and a serialized FMU state that reproduces the outputs
"""

from __future__ import annotations

import math
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace

from fmus.python_check import no_python_check, python_symbols  # noqa: F401 (for callers)
from fmus.session import FMUSession


@dataclass
class Check:
    name: str
    problems: list[str] = field(default_factory=list)
    note: str = ""
    skipped: bool = False


@dataclass
class ValidationReport:
    path: Path
    header: list[str] = field(default_factory=list)
    checks: list[Check] = field(default_factory=list)

    @property
    def problems(self) -> list[str]:
        return [f"{c.name}: {p}" for c in self.checks for p in c.problems]

    @property
    def ok(self) -> bool:
        return not self.problems

    def text(self) -> str:
        lines = [f"{self.path}:"] + [f"  {h}" for h in self.header]
        for c in self.checks:
            if c.skipped:
                lines.append(f"  [skip] {c.name}: {c.note}")
            elif c.problems:
                lines.append(f"  [FAIL] {c.name}")
                lines += [f"         - {p}" for p in c.problems]
            else:
                lines.append(f"  [ok]   {c.name}" + (f": {c.note}" if c.note else ""))
        n = len(self.problems)
        lines.append("clean: no problems found" if n == 0 else f"{n} problem(s) found")
        return "\n".join(lines)


def _platform_binary(md) -> str:
    import fmpy

    plat = fmpy.platform_tuple if str(md.fmiVersion).startswith("3") else fmpy.platform
    return f"binaries/{plat}/{md.coSimulation.modelIdentifier}{fmpy.sharedLibraryExtension}"


def _is_fxsmc(md) -> bool:
    return (md.generationTool or "").startswith("fxsmc.fmus")


def _param_class(md):
    from controllers import PARAM_CLASSES

    return PARAM_CLASSES.get(md.modelName)


def _fxsmc_params(md):
    """The start values of an fxsmc FMU as the law's parameter dataclass (or raise)."""
    from fmus.spec import PARAMETER_RENAMES

    cls = _param_class(md)
    if cls is None:
        raise ValueError(f"modelName {md.modelName!r} is not a known law")
    inverse = {v: k for k, v in PARAMETER_RENAMES.items()}
    params = [v for v in md.modelVariables if v.causality == "parameter"]
    n = sum(1 for v in md.modelVariables if v.name.startswith("tau["))
    if str(md.fmiVersion).startswith("3"):  # arrays: the elements as FMI 2.0 names them
        n = int(next(v.start for v in md.modelVariables if v.name == "n"))
        values = [float(x) for v in params for x in str(v.start).split()]
        params = [SimpleNamespace(name=f"{v.name}[{i + 1}]" if v.dimensions else v.name)
                  for v in params for i in range(len(str(v.start).split()))]
    else:
        values = [float(v.start) for v in params]
    obj = cls.from_vector(values, n)
    expected = [inverse.get(v.name.partition("[")[0], v.name.partition("[")[0])
                + v.name[len(v.name.partition("[")[0]):] for v in params]
    if obj.names() != expected:
        raise ValueError(f"parameters {expected} are not {cls.__name__}'s {obj.names()}")
    return obj


def check_fmu(path: str | Path) -> ValidationReport:
    """Run every check on the FMU at `path`; never raises for a bad FMU."""
    import os

    # fmpy changes into the binary's folder to load it and stays there when loading fails;
    # that folder is deleted with the check's temporary copy, so restore the working folder
    cwd = os.getcwd()
    try:
        return _check_fmu(path)
    finally:
        os.chdir(cwd)


def _check_fmu(path: str | Path) -> ValidationReport:
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    path = Path(path)
    report = ValidationReport(path)
    if not path.is_file():
        report.checks.append(Check("file", [f"{path} is not a file"]))
        return report
    try:
        with zipfile.ZipFile(path) as zf:
            names = set(zf.namelist())
    except zipfile.BadZipFile as exc:
        report.checks.append(Check("file", [f"not a zip archive: {exc}"]))
        return report

    c = Check("fmpy validation")
    try:
        c.problems += validate_fmu(str(path))
    except Exception as exc:  # fmpy raises for some broken files
        c.problems.append(str(exc))
    c.note = "no problems"
    report.checks.append(c)
    try:
        md = read_model_description(str(path), validate=False)
    except Exception as exc:
        report.checks.append(Check("modelDescription.xml", [f"unreadable: {exc}"]))
        return report
    inputs = [v for v in md.modelVariables if v.causality == "input"]
    outputs = [v for v in md.modelVariables if v.causality == "output"]
    params = [v for v in md.modelVariables if v.causality == "parameter"]
    report.header += [
        f"FMI {md.fmiVersion} '{md.modelName}', GUID {md.guid}",
        f"{len(inputs)} inputs, {len(outputs)} outputs, {len(params)} parameters; generated "
        f"by {md.generationTool or 'an unknown tool'}",
    ]

    c = Check("interface")
    cs_ = md.coSimulation
    if md.fmiVersion not in ("2.0", "3.0"):
        c.problems.append(f"fmiVersion is {md.fmiVersion}, expected 2.0 or 3.0")
    if cs_ is None:
        c.problems.append("no <CoSimulation> element")
        report.checks.append(c)
        return report
    if cs_.needsExecutionTool:
        c.problems.append("needsExecutionTool is true: the FMU needs another program")
    for flag in ("canGetAndSetFMUstate", "canSerializeFMUstate"):
        if not getattr(cs_, flag):
            c.problems.append(f"{flag} is false")
    report.checks.append(c)

    c = Check("binary")
    binary = _platform_binary(md)
    if binary not in names:
        c.problems.append(f"{binary} is missing (binaries: "
                          f"{sorted(n for n in names if n.startswith('binaries/'))})")
    report.checks.append(c)

    c = Check("sources")
    srcs = md.buildConfigurations[0].sourceFileSets[0].sourceFiles \
        if md.buildConfigurations else []
    if not srcs:
        c.skipped, c.note = True, "no <SourceFiles> (a binary-only FMU)"
    for s in srcs:
        if f"sources/{s}" not in names:
            c.problems.append(f"<SourceFiles> lists {s}, but sources/{s} is not in the FMU")
    if srcs and not c.problems:
        more = sum(n.startswith("sources/") for n in names) - len(srcs)
        c.note = f"{', '.join(srcs)} (+ {more} more files)"
    report.checks.append(c)

    fxsmc = _is_fxsmc(md)
    c = Check("parameters")
    if not fxsmc:
        c.skipped, c.note = True, "not an fxsmc FMU"
    elif _param_class(md) is None:  # the plant or the reference: no Python dataclass
        c.note = "start values checked by the FMU's own rules (the smoke run initialises)"
    else:
        import warnings

        from controllers.params import ParameterError, ParameterWarning

        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", ParameterWarning)
                p = _fxsmc_params(md)
            c.note = f"start values are a valid {type(p).__name__}"
        except (ParameterError, ValueError) as exc:
            c.problems.append(str(exc))
    report.checks.append(c)

    if binary not in names:
        return report
    with tempfile.TemporaryDirectory(prefix="fxsmc-validate-") as tmp:
        with zipfile.ZipFile(path) as zf:
            zf.extractall(tmp)
        lib = Path(tmp) / binary
        _ldd_check(report, lib)
        if str(md.fmiVersion).startswith("3"):
            report.checks.append(_smoke_run3(md, tmp))
            return report
        report.checks.append(_smoke_run(md, tmp))
        if fxsmc:
            report.checks.append(_bad_input_run(md, tmp))
    return report


def _smoke_run3(md, unzipdir: str) -> Check:
    from fmus.fmi3 import run_check

    c = Check("run (FMI 3.0)")
    c.problems, c.note = run_check(md, unzipdir)
    return c


def _ldd_check(report: ValidationReport, lib: Path) -> None:
    c = Check("no Python needed")
    c.problems, c.note, c.skipped = no_python_check(lib)
    report.checks.append(c)


def _smoke_run(md, unzipdir: str) -> Check:
    import numpy as np

    c = Check("smoke run")
    out_vrs = [v.valueReference for v in md.modelVariables if v.causality == "output"]
    h = (md.defaultExperiment.stepSize if md.defaultExperiment and
         md.defaultExperiment.stepSize else 1e-3)
    h = float(h)
    try:
        for round_ in range(2):
            s = FMUSession(unzipdir, instance_name=f"validate{round_}", model_description=md)
            try:
                fmu = s.fmu
                fmu.setupExperiment(startTime=0.0)
                fmu.enterInitializationMode()
                fmu.exitInitializationMode()
                t = 0.0
                for k in range(100):
                    fmu.doStep(t, h)
                    t = (k + 1) * h
                y = np.array(fmu.getReal(out_vrs))
                if not np.all(np.isfinite(y)):
                    c.problems.append(f"non-finite outputs after 100 steps: {y.tolist()}")
                state = fmu.getFMUstate()
                ser = fmu.serializeFMUstate(state)
                ref = []
                for k in range(100, 110):
                    fmu.doStep(t, h)
                    t = (k + 1) * h
                    ref.append(fmu.getReal(out_vrs))
                fmu.setFMUstate(state)
                t = 100 * h
                again = []
                for k in range(100, 110):
                    fmu.doStep(t, h)
                    t = (k + 1) * h
                    again.append(fmu.getReal(out_vrs))
                if again != ref:
                    c.problems.append("fmi2SetFMUstate does not reproduce the outputs")
                fmu.freeFMUstate(state)
                state2 = fmu.deSerializeFMUstate(ser)
                fmu.setFMUstate(state2)
                t = 100 * h
                third = []
                for k in range(100, 110):
                    fmu.doStep(t, h)
                    t = (k + 1) * h
                    third.append(fmu.getReal(out_vrs))
                if third != ref:
                    c.problems.append("a deserialized FMU state does not reproduce the outputs")
                fmu.freeFMUstate(state2)
                fmu.terminate()
                fmu.reset()
            finally:
                s.close()
        c.note = f"2 x (instantiate, 110 steps of {h:g} s, get/set + serialized state, reset, " \
                 f"free)"
    except Exception as exc:
        c.problems.append(f"{type(exc).__name__}: {exc}")
    return c


def _bad_input_run(md, unzipdir: str) -> Check:
    from fmpy.fmi2 import fmi2Error

    c = Check("refuses bad input")
    var = {v.name: v for v in md.modelVariables}
    # a law: a value its rules refuse; the plant and the reference: a non-finite parameter
    if _param_class(md) is not None:
        param, bad = "uncertainty_scale", 1.5
    else:
        param = next(v.name for v in md.modelVariables
                     if v.causality == "parameter" and v.type == "Real")
        bad = math.nan
    inputs = [v.name for v in md.modelVariables if v.causality == "input"]
    try:
        s = FMUSession(unzipdir, instance_name="validate-bad", model_description=md)
        try:
            fmu = s.fmu
            start = float(var[param].start)
            fmu.setupExperiment(startTime=0.0)
            s.set_real({param: bad})
            fmu.enterInitializationMode()
            st = s.status("fmi2ExitInitializationMode")
            if st != fmi2Error or not any(param in m for m in s.errors()):
                c.problems.append(f"{param} = {bad}: exitInitializationMode returned "
                                  f"{st}, messages {s.errors()}")
            s.set_real({param: start})
            fmu.exitInitializationMode()
            if inputs:
                s.set_real({inputs[0]: math.nan})
                st = s.status("fmi2DoStep", 0.0, 1e-3, 1)
                if st != fmi2Error or not any(inputs[0] in m for m in s.errors()):
                    c.problems.append(f"{inputs[0]} = nan: fmi2DoStep returned {st}")
            st = s.status("fmi2DoStep", 0.0, -1e-3, 1)
            if st != fmi2Error:
                c.problems.append(f"a negative step: fmi2DoStep returned {st}")
        finally:
            s.close()
        c.note = (f"invalid parameter ({param}), "
                  + ("non-finite input, " if inputs else "")
                  + "negative step all refused with a message")
    except Exception as exc:
        c.problems.append(f"{type(exc).__name__}: {exc}")
    return c
