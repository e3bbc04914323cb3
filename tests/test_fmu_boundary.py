"""The FMUs at the FMI boundary: parameter rules, bad input, wrong calls, state, instances.

Every refusal is checked twice: the status the call returns and the message the FMU logs
(captured through fmpy's logger callback). Parameter messages are compared with the
Python dataclasses' own (`controllers.params.violations`): the C checks are generated
from the same `Rule` objects.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from fmpy import extract

from controllers import named_params
from controllers.params import ParameterError, ParameterWarning, violations
from fmus.session import FMUSession
from fmus.spec import PARAMETER_RENAMES
from tests.fmu_host import support

OK, WARNING, ERROR = 0, 1, 3


@pytest.fixture(scope="module")
def unzipped(tmp_path_factory):
    """law -> extracted directory of its paper FMU (shared by the module's sessions)."""
    out = {}
    for law in support.LAWS:
        path = support.fmu_path(tmp_path_factory, law)
        out[law] = extract(str(path), unzipdir=str(tmp_path_factory.mktemp(f"x-{law}")))
    return out


@pytest.fixture
def session_of(unzipped):
    opened = []

    def make(law: str, name: str = "test", logging_on: bool = False) -> FMUSession:
        s = FMUSession(unzipped[law], instance_name=name, logging_on=logging_on)
        opened.append(s)
        return s

    yield make
    for s in opened:
        s.close()


def _fmu_name(python_name: str) -> str:
    base, bracket, rest = python_name.partition("[")
    return PARAMETER_RENAMES.get(base, base) + bracket + rest


def _unchecked(law: str, **values):
    """The paper set with `values` forced in, bypassing the dataclass's own check."""
    p = named_params(law)
    for k, v in values.items():
        object.__setattr__(p, k, v)
    return p


def _fmu_values(p) -> dict[str, float]:
    return {_fmu_name(n): v for n, v in zip(p.names(), p.to_vector(), strict=True)}


def _strip(fn: str, messages: list[str]) -> list[str]:
    return [m[len(fn) + 2:] for m in messages if m.startswith(fn + ": ")]


# --------------------------------------------------------------------------------------
# parameters


BAD_SETS = [
    ("FxNTSMC", {"q": 4.0}),                       # odd
    ("FxNTSMC", {"eta": 5.5}),                     # odd and ratio
    ("FxNTSMC", {"q": 5.0, "eta": 3.0}),           # ratio eta/q < 1
    ("FxNTSMC", {"q": 3.0, "eta": 7.0}),           # ratio eta/q > 2
    ("FxNTSMC", {"Gamma": (0.4, -1.0, 0.4)}),      # positive, per joint
    ("FxNTSMC", {"K": 0.0, "B": -0.1}),            # positive, twice
    ("FxNTSMC", {"beta": 2.0}),                    # greater
    ("FxNTSMC", {"uncertainty_scale": 1.0}),       # scale
    ("FxNTSMC", {"uncertainty_scale": -0.1}),      # scale
    ("FxNTSMC", {"lam": 0.0}),                     # positive
    ("FxNTSMC", {"lam": 0.0, "kappa2": (0.0, 180.0, 180.0)}),  # positive; no Eq. 28 warning
    ("NFTSMC1", {"omega1": 1.0}),                  # interval
    ("NFTSMC1", {"e_min": 0.0, "K1": -5.0}),       # positive
    ("NFTSMC2", {"omega2": 0.0}),                  # interval
    ("NFTSMC2", {"sigma2": -1.2, "uncertainty_scale": 2.0}),
]


@pytest.mark.parametrize("law, values", BAD_SETS,
                         ids=[f"{law}-{'-'.join(v)}" for law, v in BAD_SETS])
def test_invalid_parameters_fail_exit_initialization_with_pythons_messages(session_of, law,
                                                                           values):
    p = _unchecked(law, **values)
    py_errors, py_warnings = violations(p)
    assert py_errors, "the case must be invalid in Python too"
    with pytest.raises(ParameterError):
        type(p)(**p.as_dict())
    s = session_of(law)
    u0 = support.input_sequence(p.n_dof or 3, 0)[0]
    assert support.initialise(s, u0, _fmu_values(p)) == ERROR
    fn = "fmi2ExitInitializationMode"
    errors = _strip(fn, s.errors())
    assert errors[-1] == "invalid parameters (see above); the FMU stays in initialization mode"
    errors = errors[:-1]
    assert len(errors) == len(py_errors)
    for fmu_msg, py_msg in zip(errors, py_errors, strict=True):
        assert fmu_msg.startswith(py_msg), (fmu_msg, py_msg)
        if "q_exp" in fmu_msg:  # a renamed parameter is also named as the FMU knows it
            assert fmu_msg.endswith("q_exp)")
    warn = [m for st, cat, m in s.messages if st == WARNING]
    assert _strip(fn, warn) == py_warnings
    # nothing else changed: fixing the value lets the same instance initialise
    assert s.set_real(_fmu_values(named_params(law))) == OK
    assert s.status(fn) == OK


def test_nonfinite_parameter_message_is_pythons(session_of):
    s = session_of("FxNTSMC")
    assert support.initialise(s, np.zeros(15), {"Gamma[2]": math.inf, "beta": math.nan}) == ERROR
    errors = _strip("fmi2ExitInitializationMode", s.errors())[:-1]
    with pytest.raises(ParameterError) as info:
        named_params("FxNTSMC", Gamma=(0.4, math.inf, 0.4))
    assert errors[0] == str(info.value) == "FxNTSMC.Gamma must be finite, got inf"
    assert errors[1] == "FxNTSMC.beta must be finite, got nan"
    assert len(errors) == 2  # as in Python, the rules are not checked on non-finite values


def test_eq28_warning_is_logged_and_initialisation_succeeds(session_of):
    with pytest.warns(ParameterWarning):
        p = named_params("FxNTSMC", kappa2=(180.0, 10.0, 180.0))
    _, py_warnings = violations(p)
    assert len(py_warnings) == 1
    s = session_of("FxNTSMC")
    u = support.input_sequence(3, 20)
    assert support.initialise(s, u[0], _fmu_values(p)) == WARNING
    warnings = [(cat, m) for st, cat, m in s.messages if st == WARNING]
    assert warnings == [("logStatusWarning", f"fmi2ExitInitializationMode: {py_warnings[0]}")]
    y = support.run(s, u[1:])
    np.testing.assert_array_equal(y, support.python_outputs("FxNTSMC", p.to_vector(), u))


def test_tunable_parameter_change_is_checked_and_takes_effect(session_of):
    law = "FxNTSMC"
    s = session_of(law)
    u = support.input_sequence(3, 40)
    p0 = named_params(law)
    assert support.initialise(s, u[0]) == OK
    y1 = support.run(s, u[1:21])
    # a valid change in step mode takes effect from the next evaluation
    assert s.set_real({"K": 7.5, "Gamma[3]": 0.5}) == OK
    y2 = support.run(s, u[21:], k0=20)
    p1 = replace(p0, K=7.5, Gamma=(0.4, 0.4, 0.5))
    ref1 = support.python_outputs(law, p0.to_vector(), u[:21])
    f = support.functions(law)
    # continue the Python reference from the same state with the new theta
    n = 3
    x = np.asarray(f.init(u[0, :n], u[0, n:2 * n], p0.to_vector())).reshape(-1)
    for k in range(1, 21):
        uk = u[k]
        x = np.asarray(f.step(x, uk[:n], uk[n:6], uk[6:9], uk[9:12], uk[12:], 0.0, support.H,
                              p0.to_vector())[0]).reshape(-1)
    ref2 = []
    for k in range(21, u.shape[0]):
        uk = u[k]
        xn, tau, diag = f.step(x, uk[:n], uk[n:6], uk[6:9], uk[9:12], uk[12:], 0.0, support.H,
                               p1.to_vector())
        ref2.append(np.concatenate([np.asarray(tau).ravel(), np.asarray(diag).ravel()]))
        x = np.asarray(xn).reshape(-1)
    np.testing.assert_array_equal(y1, ref1)
    np.testing.assert_array_equal(y2, np.array(ref2))
    # an invalid change is refused as a whole and the old values stay
    n_msgs = len(s.errors())
    assert s.set_real({"K": 8.0, "beta": 1.5}) == ERROR
    new = s.errors()[n_msgs:]
    assert new[0] == "fmi2SetReal: FxNTSMC.beta = 1.5 violates the rule: beta > 2 (Eq. 30)"
    assert "previous ones stay in effect" in new[-1]
    st, vals = s.get_real(["K", "beta"])
    assert st == OK and vals == [7.5, 2.5]


# --------------------------------------------------------------------------------------
# inputs, outputs, steps


@pytest.mark.parametrize("law", support.LAWS)
def test_nonfinite_input_is_refused_and_outputs_stay_finite(session_of, law):
    s = session_of(law)
    n = 3
    u = support.input_sequence(n, 30)
    assert support.initialise(s, u[0]) == OK
    y = support.run(s, u[1:11])
    outs = support.names(s, "output")
    bad = u[11].copy()
    bad[n + 1] = math.nan  # dq[2]
    assert s.set_real(dict(zip(support.names(s, "input"), bad, strict=True))) == OK
    st, vals = s.get_real(outs)
    assert st == ERROR
    np.testing.assert_array_equal(vals, y[-1])  # the last finite outputs
    assert s.status("fmi2DoStep", 10 * support.H, support.H, 1) == ERROR
    assert any("input dq[2] = nan is not finite" in m and m.startswith("fmi2DoStep")
               for m in s.errors())
    for value in (math.inf, -math.inf):
        bad[n + 1] = value
        s.set_real({"dq[2]": value})
        assert s.status("fmi2DoStep", 10 * support.H, support.H, 1) == ERROR
    # the refused step changed nothing: continuing gives the uninterrupted sequence
    y_rest = support.run(s, u[11:], k0=10)
    ref = support.python_outputs(law, named_params(law).to_vector(), u)
    np.testing.assert_array_equal(np.vstack([y, y_rest]), ref)


@pytest.mark.parametrize("law", support.LAWS)
def test_nonfinite_output_for_finite_input_is_refused(session_of, law):
    """dq = 1e200 is finite, but C(q, dq) dq overflows: the law's torque is inf or nan."""
    s = session_of(law)
    n = 3
    u = support.input_sequence(n, 10)
    assert support.initialise(s, u[0]) == OK
    y = support.run(s, u[1:6])
    huge = u[6].copy()
    huge[n:2 * n] = 1e200
    f = support.functions(law)
    theta = named_params(law).to_vector()
    x = np.zeros(f.nx)
    tau = np.asarray(f.step(x, huge[:n], huge[n:6], huge[6:9], huge[9:12], huge[12:], 0.0,
                            support.H, theta)[1]).ravel()
    assert not np.all(np.isfinite(tau))  # the premise
    s.set_real(dict(zip(support.names(s, "input"), huge, strict=True)))
    st, vals = s.get_real(support.names(s, "output"))
    assert st == ERROR and np.all(np.isfinite(vals))
    np.testing.assert_array_equal(vals, y[-1])
    assert s.status("fmi2DoStep", 5 * support.H, support.H, 1) == ERROR
    assert any("is not finite for finite inputs" in m for m in s.errors())


@pytest.mark.parametrize("h", [0.0, -1e-3, math.nan, math.inf])
def test_nonpositive_or_nonfinite_step_is_refused(session_of, h):
    s = session_of("NFTSMC1")
    assert support.initialise(s, support.input_sequence(3, 0)[0]) == OK
    assert s.status("fmi2DoStep", 0.0, h, 1) == ERROR
    assert "communicationStepSize" in s.errors()[-1] and "must be a finite number > 0" in \
        s.errors()[-1]
    assert s.status("fmi2DoStep", 0.0, 1e-3, 1) == OK  # still usable


def test_calls_in_the_wrong_state_are_refused_and_logged(session_of):
    s = session_of("FxNTSMC")
    fmu = s.fmu

    def refused(fn, *args, fragment="illegal call"):
        n0 = len(s.errors())
        assert s.status(fn, *args) == ERROR, fn
        assert any(fragment in m for m in s.errors()[n0:]), (fn, s.errors()[n0:])

    refused("fmi2DoStep", 0.0, 1e-3, 1)                       # instantiated
    refused("fmi2ExitInitializationMode")
    refused("fmi2Terminate")
    st, _ = s.get_real(["tau[1]"])
    assert st == ERROR
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    refused("fmi2DoStep", 0.0, 1e-3, 1)                       # initialization mode
    refused("fmi2EnterInitializationMode")
    refused("fmi2SetupExperiment", 0, 0.0, 0.0, 0, 0.0)
    assert s.status("fmi2ExitInitializationMode") == OK
    refused("fmi2ExitInitializationMode")                     # step mode
    refused("fmi2EnterInitializationMode")
    n0 = len(s.errors())
    assert s.set_real({"tau[1]": 1.0}) == ERROR
    assert s.errors()[n0:] == ["fmi2SetReal: tau[1] is an output and cannot be set"]
    import ctypes

    vr = (ctypes.c_uint * 1)(10_000)
    val = (ctypes.c_double * 1)()
    assert s.status("fmi2GetReal", vr, 1, val) == ERROR
    assert "value reference 10000 does not exist" in s.errors()[-1]
    refused("fmi2DoStep", 0.5, 1e-3, 1, fragment="but the FMU is at t = 0")
    refused("fmi2SetRealInputDerivatives", vr, 1, (ctypes.c_int * 1)(1), val,
            fragment="not supported")
    refused("fmi2GetDirectionalDerivative", vr, 1, vr, 1, val, val, fragment="not provided")
    assert s.status("fmi2DoStep", 0.0, 1e-3, 1) == OK
    fmu.terminate()
    refused("fmi2DoStep", 1e-3, 1e-3, 1)                      # terminated
    refused("fmi2SetReal", vr, 0, val)
    assert fmu.getReal([s.vr["tau[1]"]])  # outputs stay readable


def test_reset_returns_to_the_initial_state(session_of):
    law = "FxNTSMC"
    s = session_of(law)
    u = support.input_sequence(3, 30)
    first = None
    for _ in range(3):
        assert support.initialise(s, u[0], {"K": 6.0}) == OK
        y = support.run(s, u[1:])
        if first is None:
            first = y
        np.testing.assert_array_equal(y, first)
        s.fmu.terminate()
        s.fmu.reset()
        # after reset: instantiated state, start values back
        s.fmu.setupExperiment(startTime=0.0)
        s.fmu.enterInitializationMode()
        st, vals = s.get_real(["K", "q[1]", "beta"])
        assert st == OK and vals == [5.0, 0.0, 2.5]
        s.fmu.reset()
    p = replace(named_params(law), K=6.0)
    np.testing.assert_array_equal(first, support.python_outputs(law, p.to_vector(), u))


def test_initial_state_is_formed_at_exit_initialization_from_the_inputs(session_of):
    s = session_of("FxNTSMC")
    u = support.input_sequence(3, 1)
    s.fmu.setupExperiment(startTime=0.0)
    s.fmu.enterInitializationMode()
    s.set_real(dict(zip(support.names(s, "input"), u[0], strict=True)))
    # in initialization mode the outputs are those the current inputs would give
    st, y_init = s.get_real(support.names(s, "output"))
    ref = support.python_outputs("FxNTSMC", named_params("FxNTSMC").to_vector(),
                                 np.vstack([u[0], u[0]]))
    assert st == OK
    np.testing.assert_array_equal(y_init, ref[0])
    assert s.status("fmi2ExitInitializationMode") == OK
    st, v2 = s.get_real([f"v2_hat[{i}]" for i in (1, 2, 3)])
    assert v2 == list(u[0, 3:6])  # x0 = (dq(0), 0), Eq. 24's initial condition


# --------------------------------------------------------------------------------------
# FMU state, instances, logging


def test_fmu_state_saved_at_10_s_restores_the_next_5_s(session_of):
    """Run 10 s, save, run 5 s, restore, run the 5 s again; and from serialized bytes."""
    law = "FxNTSMC"
    k10, k15 = 10_000, 15_000
    u = support.input_sequence(3, k15)
    a = session_of(law, "a")
    assert support.initialise(a, u[0]) == OK
    support.run(a, u[1:k10 + 1])                    # 10 s
    state = a.fmu.getFMUstate()
    blob = a.fmu.serializeFMUstate(state)
    assert isinstance(blob, bytes) and len(blob) > 0
    y1 = support.run(a, u[k10 + 1:k15 + 1], k0=k10)  # 5 s
    a.fmu.setFMUstate(state)
    y2 = support.run(a, u[k10 + 1:k15 + 1], k0=k10)  # the same 5 s again
    np.testing.assert_array_equal(y1, y2)
    a.fmu.freeFMUstate(state)
    # the serialized state restores a fresh instance, with its mode and parameters
    b = session_of(law, "b")
    state_b = b.fmu.deSerializeFMUstate(blob)
    b.fmu.setFMUstate(state_b)
    y3 = support.run(b, u[k10 + 1:k15 + 1], k0=k10)
    np.testing.assert_array_equal(y1, y3)
    b.fmu.freeFMUstate(state_b)
    # and both agree with CasADi over the whole 15 s
    ref = support.python_outputs(law, named_params(law).to_vector(), u[:k15 + 1])
    np.testing.assert_array_equal(y1, ref[k10:])


def test_corrupt_or_foreign_serialized_state_is_refused(session_of, tmp_path_factory):
    import ctypes

    from fmpy.fmi2 import fmi2FMUstate

    a = session_of("FxNTSMC", "a")
    assert support.initialise(a, support.input_sequence(3, 0)[0]) == OK
    blob = a.fmu.serializeFMUstate(a.fmu.getFMUstate())
    other = FMUSession(support.fmu_path(tmp_path_factory, "FxNTSMC", "equal-gain"))
    try:
        cases = [
            (session_of("FxNTSMC", "b"), b"Y" + blob[1:], "not a serialized state"),
            (session_of("FxNTSMC", "c"), blob[:-8], "not a serialized state"),
            (other, blob, "serialized by another FMU (GUID differs)"),  # same sizes
            (session_of("NFTSMC1", "d"), blob, "not a serialized state"),
        ]
        for s, data, fragment in cases:
            buf = ctypes.create_string_buffer(data, len(data))
            st = fmi2FMUstate()
            assert s.status("fmi2DeSerializeFMUstate", buf, len(data), ctypes.byref(st)) \
                == ERROR
            assert s.errors() and fragment in s.errors()[-1], (fragment, s.messages, s.md.guid)
    finally:
        other.close()


def test_many_instantiate_free_cycles_and_concurrent_instances(unzipped):
    u = support.input_sequence(3, 50)
    for k in range(200):
        with FMUSession(unzipped["NFTSMC2"], instance_name=f"cycle{k}") as s:
            if k % 50 == 0:
                assert support.initialise(s, u[0]) == OK
                support.run(s, u[1:5])
    # several instances, two laws, stepped interleaved, each as if alone
    sessions = [FMUSession(unzipped[law], instance_name=f"{law}{i}")
                for i, law in enumerate(["FxNTSMC", "FxNTSMC", "NFTSMC1", "FxNTSMC"])]
    try:
        seqs = [support.input_sequence(3, 50, seed=i) for i in range(len(sessions))]
        for s, seq in zip(sessions, seqs, strict=True):
            assert support.initialise(s, seq[0]) == OK
        outs: list[list] = [[] for _ in sessions]
        for k in range(1, 51):
            for j, (s, seq) in enumerate(zip(sessions, seqs, strict=True)):
                outs[j].append(support.run(s, seq[k:k + 1], k0=k - 1)[0])
        for j, s in enumerate(sessions):
            law = s.md.modelName
            ref = support.python_outputs(law, named_params(law).to_vector(), seqs[j])
            np.testing.assert_array_equal(np.array(outs[j]), ref)
    finally:
        for s in sessions:
            s.close()


def test_instantiate_refuses_a_wrong_guid_or_type(unzipped):
    import ctypes

    from fmpy.fmi2 import fmi2ModelExchange

    with FMUSession(unzipped["FxNTSMC"]) as s:
        fn = s.fmu.dll.fmi2Instantiate  # the raw C function (fmpy set its argtypes)
        cb = ctypes.byref(s.callbacks)
        assert not fn(b"x", 1, b"{00000000-0000-0000-0000-000000000000}", b"", cb, 0, 0)
        assert not fn(b"x", fmi2ModelExchange, s.md.guid.encode(), b"", cb, 0, 0)
        assert not fn(b"", 1, s.md.guid.encode(), b"", cb, 0, 0)
        msgs = s.errors()
        assert any("does not match this binary" in m for m in msgs)
        assert any("co-simulation FMU only" in m for m in msgs)
        assert any("instanceName must be a non-empty string" in m for m in msgs)


def test_debug_logging_categories(session_of):
    s = session_of("NFTSMC1", logging_on=False)
    assert support.initialise(s, support.input_sequence(3, 0)[0]) == OK
    assert not [m for _, cat, m in s.messages if cat == "logCalls"]
    import ctypes

    cats = (ctypes.c_char_p * 1)(b"logCalls")
    assert s.status("fmi2SetDebugLogging", 1, 1, cats) == OK
    s.fmu.doStep(0.0, 1e-3)
    calls = [m for _, cat, m in s.messages if cat == "logCalls"]
    assert calls and calls[-1].startswith("fmi2DoStep(currentCommunicationPoint = 0")
    bad = (ctypes.c_char_p * 1)(b"logEverything")
    assert s.status("fmi2SetDebugLogging", 1, 1, bad) == ERROR
    assert "unknown log category logEverything" in s.errors()[-1]
    declared = {c.name for c in s.md.logCategories}
    used = {cat for _, cat, _ in s.messages}
    assert used <= declared


def test_debug_logging_without_categories_applies_to_all_of_them(session_of):
    """FMI 2.0: nCategories = 0 switches every category, warnings included."""
    with pytest.warns(ParameterWarning):
        p = named_params("FxNTSMC", kappa2=(180.0, 10.0, 180.0))  # outside Eq. 28
    s = session_of("FxNTSMC", logging_on=True)
    assert s.status("fmi2SetDebugLogging", 0, 0, None) == OK
    n0 = len(s.messages)
    u0 = support.input_sequence(3, 0)[0]
    assert support.initialise(s, u0, _fmu_values(p)) == WARNING  # the status stays
    assert [cat for _, cat, _ in s.messages[n0:]] == []  # nothing logged, not the warning
    s.fmu.terminate()
    s.fmu.reset()
    assert s.status("fmi2SetDebugLogging", 1, 0, None) == OK
    assert support.initialise(s, u0, _fmu_values(p)) == WARNING
    cats = {cat for _, cat, _ in s.messages}
    assert {"logStatusWarning", "logCalls"} <= cats


STATUS_QUERIES = [  # (function, kind, ctypes type of the value, provided?)
    ("fmi2GetStatus", 0, "c_int", False),             # fmi2DoStepStatus
    ("fmi2GetRealStatus", 2, "c_double", True),       # fmi2LastSuccessfulTime
    ("fmi2GetRealStatus", 0, "c_double", False),
    ("fmi2GetIntegerStatus", 0, "c_int", False),
    ("fmi2GetBooleanStatus", 3, "c_int", True),       # fmi2Terminated
    ("fmi2GetBooleanStatus", 1, "c_int", False),
    ("fmi2GetStringStatus", 1, "c_char_p", False),
]


@pytest.mark.parametrize("fn, kind, ctype, provided", STATUS_QUERIES,
                         ids=[f"{f}-{k}" for f, k, _, _ in STATUS_QUERIES])
def test_status_queries_log_with_the_status_they_return(session_of, fn, kind, ctype, provided):
    import ctypes

    s = session_of("NFTSMC2")
    assert support.initialise(s, support.input_sequence(3, 0)[0]) == OK
    value = getattr(ctypes, ctype)()
    n0 = len(s.messages)
    st = s.status(fn, kind, ctypes.byref(value))
    new = s.messages[n0:]
    if provided:
        assert st == OK and new == []
    else:
        assert st == 2  # fmi2Discard: a kind this FMU does not provide
        assert [(m_st, cat) for m_st, cat, _ in new] == [(2, "logStatusDiscard")]
        assert new[0][2].startswith(fn + ": ")
    n0 = len(s.messages)
    assert s.status(fn, kind, None) == ERROR  # NULL value: the caller's error, as logged
    assert [(m_st, m) for m_st, _, m in s.messages[n0:]] == [(ERROR, f"{fn}: value is NULL")]


def _blob_layout(md) -> dict[str, int]:
    """Byte offsets in a serialized state (the layout documented in fxsmc_fmi2.c)."""
    n_guid = len(md.guid)
    head = 8 + 4 + n_guid + 4 + 4
    nv = len(md.modelVariables)
    return {"mode": head, "x_valid": head + 4, "time": head + 8, "h_last": head + 16,
            "vars": head + 24, "x": head + 24 + 8 * nv}


def _patched(blob: bytes, offset: int, value: float) -> bytes:
    import struct

    return blob[:offset] + struct.pack("=d", value) + blob[offset + 8:]


def _deserialize(s: FMUSession, data: bytes) -> int:
    import ctypes

    from fmpy.fmi2 import fmi2FMUstate

    buf = ctypes.create_string_buffer(data, len(data))
    st = fmi2FMUstate()
    return s.status("fmi2DeSerializeFMUstate", buf, len(data), ctypes.byref(st))


def test_deserialized_state_is_revalidated(session_of):
    a = session_of("FxNTSMC", "a")
    u = support.input_sequence(3, 10)
    assert support.initialise(a, u[0]) == OK
    support.run(a, u[1:])
    blob = a.fmu.serializeFMUstate(a.fmu.getFMUstate())
    lay = _blob_layout(a.md)
    b = session_of("FxNTSMC", "b")
    assert _deserialize(b, blob) == OK  # the premise: the untouched bytes are accepted
    vr = a.vr
    cases = [
        (lay["vars"] + 8 * vr["beta"], 1.5,
         "FxNTSMC.beta = 1.5 violates the rule: beta > 2 (Eq. 30)"),
        (lay["vars"] + 8 * vr["Gamma[2]"], math.nan, "FxNTSMC.Gamma must be finite, got nan"),
        (lay["vars"] + 8 * vr["tau[3]"], math.inf, "output tau[3] = inf is not finite"),
        (lay["x"] + 8 * 4, math.nan, "internal state delta_hat[2] = nan is not finite"),
        (lay["time"], math.inf, "time inf is not finite"),
        (lay["h_last"], -1e-3, "last step -0.001 is not a finite number > 0"),
    ]
    for offset, value, fragment in cases:
        n0 = len(b.errors())
        assert _deserialize(b, _patched(blob, offset, value)) == ERROR, fragment
        new = b.errors()[n0:]
        assert any(fragment in m for m in new), (fragment, new)
        assert all(m.startswith("fmi2DeSerializeFMUstate: ") for m in new)


def test_set_fmu_state_revalidates_and_leaves_the_instance_as_it_was(session_of):
    """A corrupted in-memory state is refused by fmi2SetFMUstate; the run goes on unchanged."""
    import ctypes

    s = session_of("FxNTSMC")
    u = support.input_sequence(3, 40)
    assert support.initialise(s, u[0]) == OK
    y1 = support.run(s, u[1:21])
    state = s.fmu.getFMUstate()
    n_vars, n_x = len(s.md.modelVariables), 6

    class Data(ctypes.Structure):
        _fields_ = [("mode", ctypes.c_int), ("x_valid", ctypes.c_int),
                    ("time", ctypes.c_double), ("h_last", ctypes.c_double),
                    ("vars", ctypes.c_double * n_vars), ("x", ctypes.c_double * n_x)]

    class Snapshot(ctypes.Structure):  # fx_snapshot of fxsmc_core.c
        _fields_ = [("next", ctypes.c_void_p), ("d", Data)]

    snap = Snapshot.from_address(state.value)
    assert snap.d.mode == 4 and snap.d.x_valid == 1  # the layout: step mode, x formed
    assert snap.d.time == pytest.approx(20 * support.H, abs=1e-15)
    for field_, index, value, fragment in [
        ("vars", s.vr["uncertainty_scale"], 1.0, "FxNTSMC.uncertainty_scale = 1 violates"),
        ("x", 0, math.inf, "internal state v2_hat[1] = inf is not finite"),
        ("vars", s.vr["s[1]"], math.nan, "output s[1] = nan is not finite"),
    ]:
        arr = getattr(snap.d, field_)
        old = arr[index]
        arr[index] = value
        n0 = len(s.errors())
        assert s.status("fmi2SetFMUstate", state) == ERROR
        assert any(fragment in m for m in s.errors()[n0:]), (fragment, s.errors()[n0:])
        arr[index] = old
    y2 = support.run(s, u[21:], k0=20)  # nothing was restored: the uninterrupted run
    ref = support.python_outputs("FxNTSMC", named_params("FxNTSMC").to_vector(), u)
    np.testing.assert_array_equal(np.vstack([y1, y2]), ref)
    s.fmu.freeFMUstate(state)


def test_outputs_in_initialization_mode_check_the_parameters_first(session_of):
    s = session_of("FxNTSMC")
    s.fmu.setupExperiment(startTime=0.0)
    s.fmu.enterInitializationMode()
    u0 = support.input_sequence(3, 0)[0]
    s.set_real(dict(zip(support.names(s, "input"), u0, strict=True)))
    assert s.set_real({"uncertainty_scale": 1.5}) == OK  # any value may be set here
    st, vals = s.get_real(["tau[1]", "s[1]"])
    assert st == ERROR
    assert vals == [0.0, 0.0]  # the start values: nothing was evaluated
    errs = _strip("fmi2GetReal", s.errors())
    assert errs[0].startswith("FxNTSMC.uncertainty_scale = 1.5 violates the rule")
    assert errs[-1] == "invalid parameters (see above); the outputs are not evaluated"
    assert not [m for st_, _, m in s.messages if st_ == WARNING]
    # a valid value: the outputs are those of the Python law
    assert s.set_real({"uncertainty_scale": 0.2}) == OK
    st, y = s.get_real(support.names(s, "output"))
    ref = support.python_outputs("FxNTSMC", named_params("FxNTSMC").to_vector(),
                                 np.vstack([u0, u0]))
    assert st == OK
    np.testing.assert_array_equal(y, ref[0])


@pytest.mark.parametrize("given", ["alloc-only", "free-only", "both"])
def test_memory_callbacks_are_used_as_a_pair_or_not_at_all(unzipped, given):
    """Memory from one allocator is never handed to the other's free."""
    import ctypes

    from fmpy import calloc, free
    from fmpy.fmi2 import (
        fmi2CallbackAllocateMemoryTYPE,
        fmi2CallbackFreeMemoryTYPE,
        fmi2CallbackFunctions,
        fmi2FMUstate,
    )

    ours: set[int] = set()
    calls = {"alloc": 0, "free": 0, "foreign_free": 0}

    def host_alloc(nobj, size):
        calls["alloc"] += 1
        ptr = calloc(nobj, size)
        ours.add(ptr)
        return ptr

    def host_free(ptr):
        if ptr is None:
            return
        calls["free"] += 1
        if ptr not in ours:
            calls["foreign_free"] += 1  # not ours: leaked rather than freed wrongly
            return
        ours.discard(ptr)
        free(ptr)

    with FMUSession(unzipped["NFTSMC1"]) as s:
        cb = fmi2CallbackFunctions()
        cb.logger = s.callbacks.logger
        if given in ("alloc-only", "both"):
            cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(host_alloc)
        if given in ("free-only", "both"):
            cb.freeMemory = fmi2CallbackFreeMemoryTYPE(host_free)
        dll = s.fmu.dll
        comp = dll.fmi2Instantiate(b"pair", 1, s.md.guid.encode(), b"", ctypes.byref(cb), 0, 0)
        assert comp
        state = fmi2FMUstate()
        assert dll.fmi2GetFMUstate(comp, ctypes.byref(state)) == OK
        assert dll.fmi2FreeFMUstate(comp, ctypes.byref(state)) == OK
        dll.fmi2FreeInstance(comp)
    assert calls["foreign_free"] == 0
    if given == "both":
        assert calls["alloc"] == 3 and calls["free"] == 3 and not ours  # instance, name, state
    else:
        assert calls["alloc"] == 0 and calls["free"] == 0
