"""A system's component FMUs as fmpy instances: one way to open one and to set or read a
variable of any type, for the system FMU's check (fmus/system/container.py) and the ordered
run of an .ssp (cosim/system_run.py).

    fmu, unzipdir = open_component(system.component("law"), tmp / "law")
    fmu.instantiate(); set_value(fmu, system.variable("law.beta"), 2.5)
    get_value(fmu, system.variable("law.beta"))      # 2.5
"""

from __future__ import annotations

from pathlib import Path


def open_component(component, unzip_dir: str | Path | None = None):
    """(fmpy's FMU2Slave of `component`, a fmus.system.model.ResolvedComponent, named by
    its component name; the directory it is extracted to). Not yet instantiated. Without
    `unzip_dir` the FMU goes to a new temporary directory, which the caller removes."""
    from fmpy import extract
    from fmpy.fmi2 import FMU2Slave

    md = component.model_description
    d = extract(str(component.fmu), None if unzip_dir is None else str(unzip_dir))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=d,
                    modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName=component.name)
    return fmu, d


def set_value(fmu, variable, value) -> None:
    """Set one variable (fmpy ModelVariable) with the setter of its type; an Enumeration is
    set as an Integer (FMI 2.0)."""
    vr = [variable.valueReference]
    if variable.type == "Real":
        fmu.setReal(vr, [float(value)])
    elif variable.type in ("Integer", "Enumeration"):
        fmu.setInteger(vr, [int(value)])
    elif variable.type == "Boolean":
        fmu.setBoolean(vr, [bool(value)])
    else:
        fmu.setString(vr, [str(value)])


def get_value(fmu, variable):
    """The value of one variable as Python float, int, bool or str."""
    vr = [variable.valueReference]
    if variable.type == "Real":
        return fmu.getReal(vr)[0]
    if variable.type in ("Integer", "Enumeration"):
        return fmu.getInteger(vr)[0]
    if variable.type == "Boolean":
        return bool(fmu.getBoolean(vr)[0])
    return fmu.getString(vr)[0].decode()
