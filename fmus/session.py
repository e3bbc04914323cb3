"""One FMU instance through fmpy's `FMU2Slave` (or `FMU3Slave` for an FMI 3.0 FMU: the
version is read from its modelDescription.xml), with everything the FMU logs captured.

    with FMUSession("FxNTSMC.fmu") as s:
        s.fmu.setupExperiment(startTime=0.0)          # fmpy's API (raises on fmi2Error)
        status = s.status("fmi2ExitInitializationMode")  # or: the status, never raising
        s.messages                                    # [(status, category, message), ...]

Used by the FMU master (cosim/master.py), `fmus.validate` and the tests.
"""

from __future__ import annotations

import ctypes
import shutil
from pathlib import Path


class FMUSession:
    """Instantiate the co-simulation FMU at `path` (a .fmu file or an extracted directory).

    A .fmu file is extracted to a temporary directory that `close` removes.
    """

    def __init__(self, path: str | Path, *, instance_name: str = "instance",
                 logging_on: bool = False, model_description=None) -> None:
        from fmpy import calloc, extract, free, read_model_description
        from fmpy.fmi2 import (
            FMU2Slave,
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
        )

        path = Path(path)
        self.md = model_description or read_model_description(str(path))
        if self.md.coSimulation is None:
            raise ValueError(f"{path}: not a co-simulation FMU")
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.messages: list[tuple[int, str, str]] = []
        self.fmi_version = 3 if str(self.md.fmiVersion).startswith("3") else 2
        if self.fmi_version == 3:
            self._open3(path, instance_name, logging_on)
            return

        def log(_env, _name, status, category, message):
            # the fxsmc glue passes a finished text as the printf format, '%' doubled
            text = (message or b"").decode(errors="replace").replace("%%", "%")
            self.messages.append((int(status), (category or b"").decode(errors="replace"),
                                  text))

        # The ctypes callbacks must live as long as the instance: keep them on self. fmpy's
        # logger proxy (fmpy.logging.addLoggerProxy, which formats printf arguments) is not
        # used: it keeps one logger per process, so with two instances every message would
        # go to the last one registered. The fxsmc FMUs format their messages themselves.
        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = fmi2CallbackLoggerTYPE(log)
        self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)

        self._own_dir = path.is_file()
        self.unzipdir = extract(str(path)) if self._own_dir else str(path)
        self._closed = False
        try:
            self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzipdir,
                                 modelIdentifier=self.md.coSimulation.modelIdentifier,
                                 instanceName=instance_name)
        except BaseException:
            self._remove_dir()
            raise
        try:
            self.fmu.instantiate(callbacks=self.callbacks, loggingOn=logging_on)
        except BaseException:
            self.fmu.freeLibrary()
            self._remove_dir()
            raise
        if not self.fmu.component:
            self.fmu.freeLibrary()
            self._remove_dir()
            raise RuntimeError(f"fmi2Instantiate failed: {self.last_message()}")

    def _open3(self, path: Path, instance_name: str, logging_on: bool) -> None:
        """The FMI 3.0 instance: fmpy's FMU3Slave, our logger (FMI 3.0 passes plain text)."""
        from fmpy import extract
        from fmpy.fmi3 import FMU3Slave

        def log(_env, status, category, message):
            self.messages.append((int(status), (category or b"").decode(errors="replace"),
                                  (message or b"").decode(errors="replace")))

        self._log3 = log
        self._own_dir = path.is_file()
        self.unzipdir = extract(str(path)) if self._own_dir else str(path)
        self._closed = False
        try:
            self.fmu = FMU3Slave(guid=self.md.guid, unzipDirectory=self.unzipdir,
                                 modelIdentifier=self.md.coSimulation.modelIdentifier,
                                 instanceName=instance_name)
        except BaseException:
            self._remove_dir()
            raise
        try:
            self.fmu.instantiate(loggingOn=logging_on, logMessage=log)
        except BaseException:
            self.fmu.freeLibrary()
            self._remove_dir()
            raise RuntimeError(f"fmi3InstantiateCoSimulation failed: {self.last_message()}") \
                from None

    # -- calls ---------------------------------------------------------------------------
    def status(self, function: str, *args) -> int:
        """Call the fmi2 function `function` on this instance; return its status."""
        from fmpy.fmi1 import FMICallException

        try:
            res = getattr(self.fmu, function)(self.fmu.component, *args)
        except FMICallException as exc:
            return int(exc.status)
        return int(res) if isinstance(res, int) else 0

    def set_real(self, values: dict[str, float]) -> int:
        """fmi2SetReal by name; returns the status."""
        names = list(values)
        vr = (ctypes.c_uint * len(names))(*[self.vr[n] for n in names])
        val = (ctypes.c_double * len(names))(*[float(values[n]) for n in names])
        return self.status("fmi2SetReal", vr, len(names), val)

    def get_real(self, names: list[str]) -> tuple[int, list[float]]:
        """fmi2GetReal by name; returns (status, values) even when the status is an error."""
        vr = (ctypes.c_uint * len(names))(*[self.vr[n] for n in names])
        val = (ctypes.c_double * len(names))()
        st = self.status("fmi2GetReal", vr, len(names), val)
        return st, list(val)

    def errors(self) -> list[str]:
        return [m for s, _, m in self.messages if s >= 3]

    def last_message(self) -> str:
        errs = self.errors()
        if errs:
            return errs[-1]
        return self.messages[-1][2] if self.messages else "no message logged"

    # -- life cycle ----------------------------------------------------------------------
    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        try:
            self.fmu.freeInstance()  # also unloads the library
        finally:
            self._remove_dir()

    def _remove_dir(self) -> None:
        if self._own_dir:
            shutil.rmtree(self.unzipdir, ignore_errors=True)

    def __enter__(self) -> FMUSession:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
