"""The closed loop's per-step shortcuts keep what they short-cut (issue 15).

The FMU controller calls fmi2SetReal/GetReal/DoStep (fmi3SetFloat64/GetFloat64/DoStep) from
the library directly instead of through fmpy's wrappers; the plant checks a float64 (n,)
torque by its sum and validates the same (h, substeps) objects once. Each is compared here
with the long way: fmpy's own wrappers, and the full checks with their messages.
"""

from __future__ import annotations

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from cosim.master import FMUController, fmu_controller
from cosim.parts import law_params
from cosim.scenario import Scenario
from plant._common import PlantInputError, check_vector
from plant.disturbance import paper_disturbance
from plant.pybullet_plant import PyBulletPlant
from tests.conftest import PAPER_Q0


def _fmpy_exchange(controller):
    """The same exchange through fmpy's wrapped functions (status checks of fmpy's _call)."""
    fmu, u, y = controller.fmu, controller._u, controller._y
    vi, vo = controller.input_vrs, controller.output_vrs
    if controller.fmi_version == 3:
        def exchange(t):
            fmu.setFloat64(vi, u.tolist())
            y[:] = fmu.getFloat64(vo, y.size)
            fmu.doStep(t, controller.h)
    else:
        def exchange(t):
            fmu.setReal(vi, u.tolist())
            y[:] = fmu.getReal(vo)
            fmu.doStep(t, controller.h)
    return exchange


def _run(controller, steps, q_nan_at=None):
    """(tau, diag) of each step on a fixed input sequence, or the exception it ended in."""
    rng = np.random.default_rng(7)
    controller.reset(np.array(PAPER_Q0), np.zeros(3))
    out = []
    for k in range(steps):
        q = np.array(PAPER_Q0) + 0.01 * rng.standard_normal(3)
        if k == q_nan_at:
            q[1] = np.nan
        try:
            tau, diag = controller.step(k * controller.h, q, rng.standard_normal(3),
                                        *rng.standard_normal((3, 3)))
        except Exception as exc:  # compared below
            return out, (type(exc), str(exc))
        out.append((tau, diag))
    return out, None


def _controllers(law, fmi_version, tmp_path):
    scenario = Scenario(law=law)
    if fmi_version == 2:
        return fmu_controller(scenario), fmu_controller(scenario)
    from fmus.build import build_fmu
    from tests.fmu_host import support

    path = build_fmu(law, support.urdf_text(3), tmp_path / f"{law}.fmu", params="paper",
                     fmi_version=3)
    params = law_params(scenario, 3)
    return (FMUController(path, params, scenario.step_s),
            FMUController(path, params, scenario.step_s, instance_name="wrapped"))


@pytest.mark.parametrize("law, fmi_version", [("FxNTSMC", 2), ("NFTSMC2", 2), ("FxNTSMC", 3)])
def test_direct_fmu_calls_equal_fmpys_wrappers_bit_for_bit(law, fmi_version, tmp_path):
    direct, wrapped = _controllers(law, fmi_version, tmp_path)
    with direct, wrapped:
        assert direct.fmi_version == wrapped.fmi_version == fmi_version
        wrapped._exchange = _fmpy_exchange(wrapped)
        a, end_a = _run(direct, 300)
        b, end_b = _run(wrapped, 300)
        assert end_a is None and end_b is None and len(a) == len(b) == 300
        for (ta, da), (tb, db) in zip(a, b, strict=True):
            assert ta.tobytes() == tb.tobytes() and da.tobytes() == db.tobytes()
        # a refused step (the glue rejects a non-finite input): the same error either way
        a, end_a = _run(direct, 50, q_nan_at=20)
        b, end_b = _run(wrapped, 50, q_nan_at=20)
        assert len(a) == len(b) == 20 and end_a == end_b and end_a is not None
        assert end_a[0].__name__ == "FMUStepRefused" and "t = 0.02 s" in end_a[1]


def test_direct_calls_raise_fmpys_exception_with_the_status():
    """A status above fmi2Warning raises FMICallException(function, status) as fmpy does;
    fmi2Warning (1) does not. The library functions are swapped for ones answering it."""
    with fmu_controller(Scenario()) as c:
        c.reset(np.array(PAPER_Q0), np.zeros(3))
        names = c._exchange.__code__.co_freevars
        cells = dict(zip(names, c._exchange.__closure__, strict=True))
        calls = {"set_": "fmi2SetReal", "get": "fmi2GetReal", "step": "fmi2DoStep"}
        real = {which: cells[which].cell_contents for which in calls}
        try:
            for which in calls:
                cells[which].cell_contents = lambda *a: 1
            c._exchange(0.0)  # warnings only: no exception
            for which, fname in calls.items():
                for status in (2, 3, 4):
                    cells[which].cell_contents = lambda *a, s=status: s
                    with pytest.raises(FMICallException) as info:
                        c._exchange(0.0)
                    assert info.value.status == status and info.value.function == fname
                    assert str(info.value) == str(FMICallException(fname, status))
                cells[which].cell_contents = lambda *a: 0
        finally:
            for which, fn in real.items():
                cells[which].cell_contents = fn


@pytest.fixture
def plant(arm3_urdf):
    with PyBulletPlant(arm3_urdf, disturbance=paper_disturbance()) as p:
        p.reset(PAPER_Q0, (0.0, 0.0, 0.0))
        yield p


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_cheap_torque_check_gives_the_full_checks_message(plant, bad):
    tau = np.array([1.0, bad, 2.0])
    with pytest.raises(PlantInputError) as full:
        check_vector("tau", tau, 3)
    with pytest.raises(PlantInputError) as got:
        plant.step(tau, 1e-3, 10)
    assert str(got.value) == str(full.value) and "tau[2]" in str(got.value)
    assert plant.t == 0.0


def test_huge_finite_torques_overflowing_the_sum_are_accepted(arm3_urdf):
    """A sum that overflows is no proof of a bad entry: such torques step as a list would."""
    huge = np.array([1e308, 1e308, 0.0])
    runs = []
    for tau in (huge, huge.tolist()):
        with PyBulletPlant(arm3_urdf) as p:
            p.reset(PAPER_Q0, (0.0, 0.0, 0.0))
            try:
                p.step(tau, 1e-3, 2)
                runs.append(("ok", p.q.tobytes()))
            except PlantInputError as exc:
                runs.append(("refused", str(exc)))
    assert runs[0] == runs[1]


def test_step_sizes_are_checked_for_every_new_value(plant):
    h, n = 1e-3, 10
    plant.step(np.zeros(3), h, n)
    plant.step(np.zeros(3), h, n)  # the very objects: validated once
    for bad_h in (float("nan"), 0.0, -1e-3):
        with pytest.raises(PlantInputError, match="step h"):
            plant.step(np.zeros(3), bad_h, n)
    with pytest.raises(PlantInputError, match="substeps"):
        plant.step(np.zeros(3), h, 0)
    with pytest.raises(PlantInputError, match="substeps"):
        plant.step(np.zeros(3), h, 1.5)
    plant.step(np.zeros(3), np.float64(2e-3), 4)  # another value after the cached one
    assert plant.last_ddq.shape == (4, 3) and abs(plant.t - 4e-3) < 1e-15


def test_native_ddq_rows_are_fresh_each_step(plant):
    """last_ddq comes from a NaN template copied per step: earlier steps' arrays stay."""
    plant.step(np.zeros(3), 1e-3, 10, accelerations="first")
    first = plant.last_ddq
    kept = first.copy()
    plant.step(np.ones(3), 1e-3, 10, accelerations="first")
    assert plant.last_ddq is not first
    assert np.array_equal(first, kept, equal_nan=True)
    assert np.isnan(first[1:]).all() and np.isfinite(first[0]).all()
