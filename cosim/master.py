"""The FMU path of the closed loop: a controller that drives the law's FMU through fmpy.

    controller = fmu_controller(scenario)     # builds (or reuses) the FMU, instantiates it
    controller.reset(q0, dq0)                 # parameters, initial inputs, initialization
    tau, diag = controller.step(t, q, dq, q_d, dq_d, ddq_d)
    controller.close()

The protocol is `cosim.parts.PythonController`'s, and so are the torques, bit for bit. The
FMU is a sampled controller with direct feedthrough (fmus/README.md); one communication
step k is

    fmi2SetReal(inputs = q_k, dq_k, q_d, dq_d, ddq_d at t_k)
    fmi2GetReal(tau, diag)          -> tau_k, computed from the inputs at t_k: the torque
                                       the loop holds over [t_k, t_k + h]
    fmi2DoStep(t_k, h)              -> the observer advances to x_{k+1} with these inputs

which is PythonController.step: (x_{k+1}, tau_k, diag_k) = step(x_k, u_k, t_k, h; theta).
The initial observer state x_0 = init(q0, dq0; theta) is formed at
fmi2ExitInitializationMode from the q0, dq0 that `reset` sets in initialization mode.

One FMU instance per controller (extracted once, instantiated once; `reset` re-initialises
it with fmi2Reset). Value references are resolved once, and each step makes exactly one
fmi2SetReal, one fmi2GetReal and one fmi2DoStep call on preallocated ctypes buffers.

The FMU for a scenario is built on demand into a cache, keyed on everything it is made of:
its files are generated (the law's CasADi C for this URDF, gravity and parameter set, our
tables and glue, the FMI headers, modelDescription.xml; no compiler run) and hashed with the
flags and the compiler's version (`fmus.build.StagedFMU.fingerprint`), so an edited law is
a new key and a new build. Where: `$FXSMC_FMU_CACHE`, else
`<repo>/results/fmus/cache` in a source checkout, else `~/.cache/fxsmc/fmus` (the one rule
of `filerules.cache_dir`, shared with the native plant loop), one directory `<key>/` per
FMU holding `<Law>.fmu`.
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np

import filerules as files
from cosim.parts import StepRefused
from cosim.scenario import Scenario

CACHE_ENV = "FXSMC_FMU_CACHE"


class FMUError(RuntimeError):
    """An FMI call failed; the message carries what the FMU logged."""


class FMUStepRefused(FMUError, StepRefused):
    """The FMU answered fmi2Discard or fmi2Error to a call of a step: it could not go on
    from this state (e.g. a torque that is not finite). The loop records a diverged run."""


# FMI 2.0 statuses a step may end in that mean "not from here", not "broken": fmi2Discard
# (2) and fmi2Error (3). fmi2Fatal (4) leaves the instance unusable: an FMU fault.
_REFUSED = (2, 3)


def default_cache_dir() -> Path:
    return files.cache_dir(env=CACHE_ENV, checkout="results/fmus/cache", user="fmus")


def fmu_cache_key(law: str, urdf_text: str, params, gravity_mps2: float) -> str:
    """The cache key of an FMU: a hash of everything that goes into it (`StagedFMU`: the
    generated C, the glue and headers, modelDescription.xml, the flags, the compiler)."""
    from fmus.build import stage_law_fmu

    with stage_law_fmu(law, urdf_text, params=params, gravity_mps2=gravity_mps2) as staged:
        return staged.fingerprint()[:_KEY_LEN]


_KEY_LEN = 20
# (law, URDF, parameters, g, glue, compiler) -> key, for this process: its Python code (the
# law, the generators) cannot change while it runs, the files read here can
_KEYS: dict[tuple, str] = {}


def _memo_key(law: str, urdf_text: str, params, gravity_mps2: float) -> tuple:
    from fmus.build import compiler_identity, find_compiler, glue_fingerprint

    return (law, urdf_text, type(params).__name__, tuple(float(v) for v in params.to_vector()),
            float(gravity_mps2), glue_fingerprint(), compiler_identity(find_compiler()))


def cached_fmu(law: str, urdf_text: str, params, *, gravity_mps2: float | None = None,
               cache_dir: str | Path | None = None) -> Path:
    """The FMU of `law` on this arm with `params` as start values, built if not cached.

    The key is `fmu_cache_key`'s: the FMU's files are generated (not compiled) and hashed,
    so an edited law, glue or template is a new key and a new build, never a stale FMU.
    gravity_mps2: the robot's g (m/s^2); None: the controllers' default, equal to the
    plants' (`controllers.nominal.DEFAULT_GRAVITY_MPS2`)."""
    from controllers.nominal import DEFAULT_GRAVITY_MPS2
    from fmus.build import stage_law_fmu

    if gravity_mps2 is None:
        gravity_mps2 = DEFAULT_GRAVITY_MPS2

    root = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    memo = _memo_key(law, urdf_text, params, gravity_mps2)
    key = _KEYS.get(memo)
    if key is not None and (root / key / f"{law}.fmu").is_file():
        return root / key / f"{law}.fmu"
    with stage_law_fmu(law, urdf_text, params=params, gravity_mps2=gravity_mps2) as staged:
        key = staged.fingerprint()[:_KEY_LEN]
        path = root / key / f"{law}.fmu"
        # built by one process while the others that want it wait (parallel jobs, test
        # workers); write() renames a temporary file into place
        files.build_once(path, staged.write)
    _KEYS[memo] = key
    return path


def fmu_for_scenario(scenario: Scenario, *, cache_dir: str | Path | None = None) -> Path:
    """The (cached) FMU of the scenario's law and named parameter set, for its arm."""
    from controllers import named_params
    from cosim.parts import arm_for

    arm = arm_for(scenario)
    params = named_params(scenario.law, scenario.params, n_dof=arm.n_dof)
    return cached_fmu(scenario.law, arm.urdf_text, params,
                      gravity_mps2=arm.gravity_mps2, cache_dir=cache_dir)


def fmu_controller(scenario: Scenario, *, cache_dir: str | Path | None = None) -> FMUController:
    """A controller for `cosim.loop.simulate` that runs the scenario's law as an FMU.

    The parameters are the scenario's (`cosim.parts.law_params`: the named set, its
    overrides and the scenario's uncertainty scale), set at every `reset`.
    """
    from cosim.parts import arm_for, law_params

    params = law_params(scenario, arm_for(scenario).n_dof)
    return FMUController(fmu_for_scenario(scenario, cache_dir=cache_dir), params,
                         scenario.step_s)


def _names(base: str, n: int) -> list[str]:
    return [f"{base}[{i + 1}]" for i in range(n)]


def _bind_variables(md, param_names: list[str], where: str) -> dict:
    """The value references the controller uses, for an FMI 2.0 (scalars q[1] ..) or FMI 3.0
    (arrays q, tau, ...) FMU: inputs q, dq, q_d, dq_d, ddq_d, outputs tau then the
    diagnostics (diag_names always element names, s[1] ..), parameters in theta order."""
    variables = {v.name: v for v in md.modelVariables}
    version = 3 if str(md.fmiVersion).startswith("3") else 2
    outs = [v for v in md.modelVariables if v.causality == "output"]
    if version == 3:
        n = int(variables["n"].start) if "n" in variables else 0
        if not outs or outs[0].name != "tau":
            raise FMUError(f"{where}: the first output must be the array tau")
        diag = [f"{v.name}[{i + 1}]" for v in outs[1:] for i in range(n)]
        try:
            inputs = [variables[b].valueReference for b in FMUController.INPUTS]
        except KeyError as exc:
            raise FMUError(f"{where}: input {exc.args[0]} missing") from None
        bases = list(dict.fromkeys(p.partition("[")[0] for p in param_names))
        missing = [p for p in bases if p not in variables]
        params = [variables[p].valueReference for p in bases if p in variables]
        n_out = n * len(outs)
    else:
        names = [v.name for v in outs]
        n = sum(1 for name in names if name.startswith("tau["))
        if names[:n] != _names("tau", n):
            raise FMUError(f"{where}: the first outputs must be tau[1..{n}], got {names}")
        diag = names[n:]
        try:
            inputs = [variables[name].valueReference
                      for base in FMUController.INPUTS for name in _names(base, n)]
        except KeyError as exc:
            raise FMUError(f"{where}: input {exc.args[0]} missing") from None
        missing = [p for p in param_names if p not in variables]
        params = [variables[p].valueReference for p in param_names if p in variables]
        n_out = len(outs)
    if missing:
        raise FMUError(f"{where}: no parameters {missing} (a {md.modelName} FMU?)")
    return {"version": version, "n": n, "diag_names": tuple(diag), "input_vrs": inputs,
            "output_vrs": [v.valueReference for v in outs], "param_vrs": params,
            "n_out": n_out}


def _bind_calls(fmu, version: int, input_vrs, output_vrs, u: np.ndarray, y: np.ndarray,
                h: float):
    """exchange(t): set the inputs from `u`, read the outputs into `y`, step h from t; one
    set, one get and one step call on ctypes buffers allocated here, once.

    The three functions are called straight from the FMU's library, not through fmpy's
    per-call wrapper (`_FMU._call`: a Python frame, the argtypes conversion, the logger
    test): fresh function objects without argtypes, every argument but t prebuilt as a
    ctypes object. The status check is fmpy's own: a status above fmi2Warning (1) raises
    fmpy's FMICallException naming the function and the status, as fmpy's wrapper does."""
    from fmpy.fmi1 import FMICallException

    vr_t, real_t, size_t = ctypes.c_uint, ctypes.c_double, ctypes.c_size_t
    vr_in = (vr_t * len(input_vrs))(*input_vrs)
    vr_out = (vr_t * len(output_vrs))(*output_vrs)
    u_ptr = ctypes.c_void_p(u.ctypes.data)
    y_ptr = ctypes.c_void_p(y.ctypes.data)
    c = ctypes.c_void_p(fmu.component)
    n_in, n_out, n_u, n_y = (size_t(v) for v in (len(input_vrs), len(output_vrs),
                                                  u.size, y.size))
    step_h, warning = real_t(h), 1
    names = (("fmi3SetFloat64", "fmi3GetFloat64", "fmi3DoStep") if version == 3
             else ("fmi2SetReal", "fmi2GetReal", "fmi2DoStep"))
    set_, get, step = (fmu.dll[name] for name in names)  # new objects: restype c_int
    set_name, get_name, step_name = names
    if version == 3:
        flags = [ctypes.c_bool() for _ in range(3)]
        last = ctypes.c_double()
        refs = [ctypes.byref(f) for f in flags] + [ctypes.byref(last)]
        no_prior = ctypes.c_bool(True)

        def exchange(t: float) -> None:
            st = set_(c, vr_in, n_in, u_ptr, n_u)
            if st > warning:
                raise FMICallException(set_name, st)
            st = get(c, vr_out, n_out, y_ptr, n_y)
            if st > warning:
                raise FMICallException(get_name, st)
            st = step(c, real_t(t), step_h, no_prior, *refs)
            if st > warning:
                raise FMICallException(step_name, st)
    else:
        no_prior = ctypes.c_int(1)  # fmi2Boolean fmi2True

        def exchange(t: float) -> None:
            st = set_(c, vr_in, n_in, u_ptr)
            if st > warning:
                raise FMICallException(set_name, st)
            st = get(c, vr_out, n_out, y_ptr)
            if st > warning:
                raise FMICallException(get_name, st)
            st = step(c, real_t(t), step_h, no_prior)
            if st > warning:
                raise FMICallException(step_name, st)
    exchange.buffers = (vr_in, vr_out, u, y)  # kept alive with the closure
    return exchange


class FMUController:
    """One instance of a control-law FMU behind the closed loop's controller protocol.

    fmu_path   an FMU built by fmus.build_fmu (any law, any arm)
    params     the law's parameter dataclass; its values are set at every reset
    step_s     the fixed communication step h (s)
    """

    INPUTS = ("q", "dq", "q_d", "dq_d", "ddq_d")

    def __init__(self, fmu_path: str | Path, params, step_s: float, *,
                 instance_name: str = "controller", logging_on: bool = False) -> None:
        from fmpy import read_model_description

        from fmus.session import FMUSession
        from fmus.spec import fmu_parameter_name

        self.h = float(step_s)
        if not (self.h > 0.0 and np.isfinite(self.h)):
            raise ValueError(f"step_s = {step_s!r} must be a finite number > 0")
        md = read_model_description(str(fmu_path))
        self.model_description = md
        param_names = [fmu_parameter_name(name) for name in params.names()]
        b = _bind_variables(md, param_names, str(fmu_path))
        self.fmi_version, self.n, self.diag_names = b["version"], b["n"], b["diag_names"]
        self.input_vrs, self.output_vrs = b["input_vrs"], b["output_vrs"]
        self.param_vrs = b["param_vrs"]
        self.theta = np.array(params.to_vector(), dtype=float)
        self._u = np.zeros(5 * self.n)
        self._y = np.zeros(b["n_out"])

        self.session = FMUSession(fmu_path, instance_name=instance_name,
                                  logging_on=logging_on, model_description=md)
        self.fmu = self.session.fmu
        self.messages = self.session.messages
        self._initialised = False
        self._closed = False
        self._exchange = _bind_calls(self.fmu, self.fmi_version, self.input_vrs,
                                     self.output_vrs, self._u, self._y, self.h)

    # -- the controller protocol -------------------------------------------------------
    def reset(self, q0, dq0) -> None:
        """(Re-)initialise: parameters, inputs q0, dq0 (reference 0), x0 = init(q0, dq0)."""
        fmu = self.fmu
        if self._initialised:
            self._call(fmu.reset)
        n = self.n
        u = np.zeros(5 * n)
        u[:n], u[n:2 * n] = np.asarray(q0, dtype=float), np.asarray(dq0, dtype=float)
        if self.fmi_version == 3:  # arrays: one value reference per signal, all elements
            self._call(fmu.setFloat64, self.param_vrs, self.theta.tolist())
            self._call(fmu.enterInitializationMode, startTime=0.0)
            self._call(fmu.setFloat64, self.input_vrs, u.tolist())
        else:
            self._call(fmu.setupExperiment, startTime=0.0)
            self._call(fmu.setReal, self.param_vrs, self.theta.tolist())
            self._call(fmu.enterInitializationMode)
            self._call(fmu.setReal, self.input_vrs, u.tolist())
        self._call(fmu.exitInitializationMode)
        self._initialised = True

    def step(self, t, q, dq, q_d, dq_d, ddq_d):
        """tau_k (n,) from the inputs at t_k, and the diagnostics; then advance the FMU."""
        np.concatenate((q, dq, q_d, dq_d, ddq_d), out=self._u)
        try:
            self._exchange(float(t))
        except Exception as exc:
            raise self._error(exc, t) from None
        y = self._y.copy()
        return y[:self.n], y[self.n:]

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        try:
            if self._initialised:
                try:
                    self.fmu.terminate()
                except Exception:  # an FMU in an error state may refuse; freeing is enough
                    pass
        finally:
            self.session.close()

    # -- helpers -----------------------------------------------------------------------
    def _call(self, fn, *args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except Exception as exc:
            raise self._error(exc) from None

    def _error(self, exc: Exception, t: float | None = None) -> FMUError:
        """The failure as an FMUError; a discard or error inside a step (t given) as an
        FMUStepRefused naming t, the call, its status and what the FMU logged."""
        text = f"{self.model_description.modelName} FMU: {str(exc).rstrip('.')}"
        logged = self.session.last_message()
        if logged:
            text += f": {logged}"
        if t is not None and getattr(exc, "status", None) in _REFUSED:
            return FMUStepRefused(f"at t = {float(t):.6g} s: {text}")
        return FMUError(text)

    def __enter__(self) -> FMUController:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
