"""The FMU files the options name, checked as what they must be before anything runs:

    check_law_fmu("--fmu", path, scenario)             # fxsmc run --fmu
    check_component_fmu("--plant-fmu", path, "plant")  # fxsmc system build --plant-fmu ...

Each refusal is a UsageError of one line naming the option and the file: a directory or no
file, not an FMU, the wrong kind of FMU (named by its modelName: the plant's, the
reference's, the sensor's or a law's), a law or arm that is not the scenario's, no binary for
this platform or one that cannot be loaded (fmpy would otherwise raise mid-run).
"""

from __future__ import annotations

from pathlib import Path

from fxsmc.usage import UsageError

# modelName -> what the FMU is (fmus/plant_fmu.py, reference_fmu.py, sensor_fmu.py; any
# other modelName is a law's)
COMPONENT_KINDS = {"Plant": "plant", "Reference": "reference", "Sensor": "sensor"}


def _model_description(option: str, path: Path):
    if path.is_dir():
        raise UsageError(f"{option} {path} is a directory; give the .fmu file")
    if not path.is_file():
        raise UsageError(f"{option} {path}: no such file")
    try:
        from fmpy import read_model_description

        return read_model_description(str(path))
    except Exception as exc:  # fmpy raises what zipfile/lxml raise: any is "not an FMU"
        raise UsageError(f"{option} {path}: not an FMU "
                         f"({(str(exc).splitlines() or [type(exc).__name__])[0]})") from None


def _kind(md) -> str:
    return COMPONENT_KINDS.get(md.modelName, "law")


def _whose(md) -> str:
    kind = _kind(md)
    return (f"it is a law's: modelName {md.modelName}" if kind == "law" else
            f"it is the {kind}'s: modelName {md.modelName}")


def check_component_fmu(option: str, fmu: str | Path, kind: str) -> None:
    """`fmu` must be an FMU of the component `kind` ("plant", "reference")."""
    path = Path(fmu)
    md = _model_description(option, path)
    if _kind(md) != kind:
        raise UsageError(f"{option} {path}: not a {kind} FMU ({_whose(md)}; build one with "
                         f"`fxsmc fmu build --component {kind}`)")


def check_law_fmu(option: str, fmu: str | Path, scenario) -> None:
    """`fmu` must be a loadable FMU of the scenario's law for as many joints as its arm."""
    from cosim.parts import arm_for

    path = Path(fmu)
    md = _model_description(option, path)
    if _kind(md) != "law":
        raise UsageError(f"{option} {path}: not a law FMU ({_whose(md)}; build one with "
                         f"`fxsmc fmu build --law {scenario.law}`)")
    if str(md.fmiVersion).startswith("3"):  # one array variable `tau` with a Dimension
        from fmus.fmi3 import element_count

        n_fmu = sum(element_count(v) for v in md.modelVariables
                    if v.causality == "output" and v.name == "tau")
    else:                                   # scalars tau[1] ... tau[n]
        n_fmu = sum(1 for v in md.modelVariables
                    if v.causality == "output" and v.name.startswith("tau["))
    n = arm_for(scenario).n_dof
    if n_fmu != n:
        raise UsageError(f"{option} {path}: an FMU for {n_fmu} joints; the arm has {n} (build "
                         f"one with `fxsmc fmu build --urdf`)")
    if md.modelName != scenario.law:
        raise UsageError(f"{option} {path}: a {md.modelName} FMU; --law is {scenario.law}")
    check_binary(option, path, md)


def check_binary(option: str, path: Path, md) -> None:
    """The FMU's shared library for this platform is in it and loads (a zeroed or foreign
    binary fails here, in one line, not inside fmpy after the run has started)."""
    import ctypes
    import tempfile
    import zipfile

    import fmpy

    fmi3 = str(md.fmiVersion).startswith("3")
    folder = f"binaries/{fmpy.platform_tuple if fmi3 else fmpy.platform}"
    name = f"{folder}/{md.coSimulation.modelIdentifier}{fmpy.sharedLibraryExtension}"
    with zipfile.ZipFile(path) as zf:
        names = zf.namelist()
        if name not in names:
            missing = (f"{folder}/ has no {Path(name).name}"
                       if any(n.startswith(folder + "/") for n in names)
                       else f"no folder {folder}/")
            how = ("the FMU carries its sources: `fxsmc fmu build` makes one with this "
                   "platform's binary" if any(n.startswith("sources/") for n in names)
                   else "`fxsmc fmu build` makes one")
            raise UsageError(f"{option} {path}: no binary for this platform ({missing}); "
                             f"{how}")
        with tempfile.TemporaryDirectory(prefix="fxsmc-fmu-check-") as tmp:
            lib = zf.extract(name, tmp)
            try:
                ctypes.CDLL(lib)
            except OSError as exc:
                reason = str(exc).replace(lib, "").strip(" :") or type(exc).__name__
                raise UsageError(f"{option} {path}: its binary {name} cannot be loaded "
                                 f"({reason}); `fxsmc fmu build` makes one for this "
                                 f"platform") from None
