"""The per-step cost of the controller in `fxsmc bench` (`fmu_step_us`, `python_step_us`):
the FMU's set/get/doStep and the in-process CasADi call, with the least around them. Kept
apart from fxsmc/bench.py, which times whole runs.
"""

from __future__ import annotations

import time
from pathlib import Path


def _fmi2_calls(fmu):
    """The FMI 2.0 calls and ctypes buffers FMUController's exchange uses (cosim.master)."""
    import ctypes

    if fmu.fmi_version != 2:
        raise ValueError(f"the per-call timings are for FMI 2.0 FMUs, not {fmu.fmi_version}")
    vi = (ctypes.c_uint * len(fmu.input_vrs))(*fmu.input_vrs)
    vo = (ctypes.c_uint * len(fmu.output_vrs))(*fmu.output_vrs)
    dbl = ctypes.POINTER(ctypes.c_double)
    f = fmu.fmu
    return (f.fmi2SetReal, f.fmi2GetReal, f.fmi2DoStep, f.component, vi, vo, len(vi), len(vo),
            fmu._u.ctypes.data_as(dbl), fmu._y.ctypes.data_as(dbl))


def bench_step_cost(law: str = "FxNTSMC", steps: int = 20_000, *,
                    cache_dir: str | Path | None = None) -> dict[str, float]:
    """Per-step cost in microseconds of the FMU path and of the in-process CasADi call.

    fmu_step       FMUController.step: pack inputs, fmi2SetReal, fmi2GetReal, fmi2DoStep
    fmu_calls      the three FMI calls alone, as the loop makes them (cosim.master's
                   exchange: the library's functions on preallocated ctypes arguments)
    fmu_set_get    fmi2SetReal + fmi2GetReal through fmpy's wrappers (the law is evaluated
                   here, lazily)
    fmu_do_step    fmi2DoStep alone through fmpy's wrapper, no getReal in between: it
                   evaluates the law itself
    python_step    PythonController.step: the CasADi step function plus numpy conversions
    casadi_call    the CasADi Function call alone, numpy arguments
    Inputs: the paper scenario's reference with a decaying error, no plant.
    """
    import numpy as np

    from controllers import build_law
    from cosim.master import fmu_controller
    from cosim.parts import PythonController, law_params, reference_for, robot_for
    from cosim.scenario import Scenario
    from plant.urdf import write_urdf

    scenario = Scenario(law=law)
    robot = robot_for(scenario)
    n = robot.n_dof
    h = scenario.step_s
    t = np.arange(steps) * h
    q_d, dq_d, ddq_d = reference_for(scenario, robot).sample(t)
    err = 0.5 * np.exp(-t)[:, None] * np.ones(n)
    q, dq = q_d + err, dq_d - err
    params = law_params(scenario, n)
    out: dict[str, float] = {}

    def per_step(fn) -> float:
        t0 = time.perf_counter()
        fn()
        return (time.perf_counter() - t0) / steps * 1e6

    fmu = fmu_controller(scenario, cache_dir=cache_dir)
    try:
        fmu.reset(q[0], dq[0])
        out["fmu_step"] = per_step(lambda: [fmu.step(t[k], q[k], dq[k], q_d[k], dq_d[k],
                                                     ddq_d[k]) for k in range(steps)])
        fmu.reset(q[0], dq[0])
        set_, get_, do_, c, vi, vo, ni, no, up, yp = _fmi2_calls(fmu)
        ts = t.tolist()

        exchange = fmu._exchange  # what the loop calls: straight from the FMU's library

        def calls():  # (every fmi2SetReal invalidates the FMU's cached evaluation)
            for k in range(steps):
                exchange(ts[k])
        out["fmu_calls"] = per_step(calls)
        fmu.reset(q[0], dq[0])

        def set_get():
            for _ in range(steps):
                set_(c, vi, ni, up)
                get_(c, vo, no, yp)
        out["fmu_set_get"] = per_step(set_get)
        fmu.reset(q[0], dq[0])
        set_(c, vi, ni, up)
        get_(c, vo, no, yp)

        def do_steps():
            for k in range(steps):
                do_(c, ts[k], h, 1)
        out["fmu_do_step"] = per_step(do_steps)
    finally:
        fmu.close()

    py = PythonController(law, write_urdf(robot), params, h, gravity_mps2=robot.gravity_mps2)
    py.reset(q[0], dq[0])
    out["python_step"] = per_step(lambda: [py.step(t[k], q[k], dq[k], q_d[k], dq_d[k],
                                                   ddq_d[k]) for k in range(steps)])
    f = build_law(law, write_urdf(robot), gravity_mps2=robot.gravity_mps2).step
    x = py.x
    theta = py.theta
    out["casadi_call"] = per_step(lambda: [f(x, q[k], dq[k], q_d[k], dq_d[k], ddq_d[k], t[k], h,
                                             theta) for k in range(steps)])
    return out
