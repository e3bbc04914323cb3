"""The control laws: surface derivatives, finiteness, the observer, the bounds, the parameters."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.integrate import quad

from controllers import LAWS, ParameterError, ParameterWarning, bounds, build_law, named_params
from controllers.fxntsmc import observer_function
from controllers.params import FxNTSMCParams, NFTSMC1Params, NFTSMC2Params, eq28_holds


@pytest.fixture(scope="module", params=LAWS)
def law(request, arm3_urdf_text):
    return build_law(request.param, arm3_urdf_text)


def _theta(name: str, pset: str = "paper", n: int = 3, **kw) -> np.ndarray:
    return np.array(named_params(name, pset, n_dof=n, **kw).to_vector())


def _vec(x) -> np.ndarray:
    return np.array(x, dtype=float).ravel()


# --- the sliding surfaces' time derivatives ---------------------------------------------------

def _smooth_error(t):
    """e1(t), e2 = de1/dt, de2/dt: a smooth error path that stays clear of |e1| = 1 and e1 = 0."""
    a = np.array([1.8, 0.5, -0.45])
    w = np.array([0.4, 1.1, 1.7])
    c = np.array([0.3, 0.1, -0.2])
    e1 = c + a * (1 + 0.2 * np.sin(w * t))
    e2 = a * 0.2 * w * np.cos(w * t)
    de2 = -a * 0.2 * w**2 * np.sin(w * t)
    return e1, e2, de2


def test_surface_rate_terms_match_a_numerical_derivative(law):
    """ds/dt as the law cancels it, D (de2/dt + R), equals d/dt of s along a smooth path.

    For FxNTSMC, R is Eq. 30's F (by derivation: gamma Phi F = d zeta/dt), for NFTSMC1/2
    the derivative terms of Eqs. 37/38 (with varphi2 where Eq. 38 prints phi2, see below).
    """
    theta = _theta(law.law)
    worst = 0.0
    for t in np.linspace(0.0, 4.0, 41):
        e1, e2, de2 = _smooth_error(t)
        assert np.all(np.abs(np.abs(e1) - 1) > 0.05) and np.all(np.abs(e1) > 0.05)
        dt = 1e-5
        sp = _vec(law.surface(*_smooth_error(t + dt)[:2], theta))
        sm = _vec(law.surface(*_smooth_error(t - dt)[:2], theta))
        numeric = (sp - sm) / (2 * dt)
        d, r = (_vec(v) for v in law.surface_rate_terms(e1, e2, theta))
        analytic = d * (de2 + r)
        worst = max(worst, float(np.max(np.abs(numeric - analytic) / (1 + np.abs(analytic)))))
    assert worst < 1e-7, worst


def test_nftsmc2_uses_varphi2_in_the_sigmoid_derivative(arm3_urdf_text):
    """Eq. 38 prints phi2 where the derivation has varphi2: with varphi2 != phi2 only the
    derivation passes the derivative check (the paper's Table 3 has them equal)."""
    lf = build_law("NFTSMC2", arm3_urdf_text)
    theta = np.array(NFTSMC2Params(varphi2=4.0, phi2=2.0).to_vector())
    e1, e2, de2 = _smooth_error(0.7)
    dt = 1e-6
    numeric = (_vec(lf.surface(*_smooth_error(0.7 + dt)[:2], theta))
               - _vec(lf.surface(*_smooth_error(0.7 - dt)[:2], theta))) / (2 * dt)
    d, r = (_vec(v) for v in lf.surface_rate_terms(e1, e2, theta))
    assert np.allclose(numeric, d * (de2 + r), rtol=1e-6, atol=1e-8)
    # the printed version differs by (phi2 - varphi2) * 2 theta2 E/(1+E)^2 |e| de
    eps2 = (2.0 / 4.0) ** (1 / (1 - 0.8))
    z = 0.9 * (np.abs(e1) - eps2)
    printed_extra = 2 * (2.0 - 4.0) * 0.9 * np.exp(-z) / (1 + np.exp(-z)) ** 2 * np.abs(e1) * e2
    assert np.max(np.abs(printed_extra)) > 1e-3  # the check above can tell them apart


# --- finiteness ---------------------------------------------------------------------------------

special = st.sampled_from([0.0, 1.0, -1.0, 1e-300, -1e-12, 1e6, -1e6, 1.0 + 1e-15])
finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, allow_infinity=False)
value = st.one_of(special, finite)
vec3 = st.lists(value, min_size=3, max_size=3)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(q=vec3, dq=vec3, qd=vec3, dqd=vec3, ddqd=vec3, x=st.lists(value, min_size=6, max_size=6),
       mode=st.sampled_from(["free", "e2=0", "e=0", "|e1|=1", "dq=0"]))
def test_no_nan_or_inf_for_any_finite_input(arm3_urdf_text, q, dq, qd, dqd, ddqd, x, mode):
    q, dq, qd, dqd = map(np.array, (q, dq, qd, dqd))
    if mode == "e2=0":
        dq = dqd.copy()
    elif mode == "e=0":
        q, dq = qd.copy(), dqd.copy()
    elif mode == "|e1|=1":
        q = qd + np.array([1.0, -1.0, 1.0])
    elif mode == "dq=0":
        dq = np.zeros(3)
    for name in LAWS:
        lf = build_law(name, arm3_urdf_text)
        xin = np.array(x) if lf.nx else np.zeros(0)
        for pset in ("paper", "equal-gain"):
            out = lf.step(xin, q, dq, qd, dqd, ddqd, 0.0, 1e-3, _theta(name, pset))
            for label, v in zip(("x_next", "tau", "diag"), out, strict=True):
                assert np.all(np.isfinite(_vec(v))), (name, pset, label, mode)


def test_fxntsmc_gamma_at_the_switch(arm3_urdf_text):
    """|e1| = 1 exactly uses gamma = eta/q (the note under Eq. 12), not the mean of both."""
    lf = build_law("FxNTSMC", arm3_urdf_text)
    theta = _theta("FxNTSMC")
    e1 = np.array([1.0, -1.0, 0.5])
    s = _vec(lf.surface(e1, np.array([0.3, 0.3, 0.3]), theta))
    g = 5 / 3
    expected = (1 + e1**2) ** g * np.arctan(e1) + 0.4 * np.abs(0.3) ** g
    assert np.allclose(s, expected, rtol=1e-14)
    mean = 0.5 * (5 / 3 + 3 / 5)
    assert not np.allclose(s[:2], ((1 + e1**2) ** mean * np.arctan(e1)
                                   + 0.4 * 0.3**mean)[:2], rtol=1e-6)


# --- the observer ----------------------------------------------------------------------------

def _observer_run(err0: float, duration_s: float = 2.0, h: float = 1e-3):
    """FxDO (Eq. 24) alone on a synthetic plant dv/dt = a_nom(t) + delta(t), |d delta/dt| <= 6."""
    f = observer_function(1)
    delta = lambda t: 4 * np.sin(1.5 * t) + 2.0  # noqa: E731
    a_nom = lambda t: 3 * np.cos(t)  # noqa: E731
    v, fine = 0.5, 20
    vh, dh, t = v, delta(0.0) + err0, 0.0
    errs = []
    for _ in range(int(round(duration_s / h))):
        a = a_nom(t)
        vh, dh = (float(z) for z in f(vh, dh, v, a, h, 18, 180, 2))
        for j in range(fine):  # the plant integrated 20x finer (midpoint in delta)
            v += h / fine * (a + delta(t + (j + 0.5) * h / fine))
        t += h
        errs.append(dh - delta(t))
    return np.array(errs)


def test_observer_converges_in_a_time_that_does_not_grow_with_the_initial_error():
    tol = 0.25  # rad/s^2: explicit Euler at h = 1 ms chatters by ~kappa2 h / 2 = 0.09 per step
    settle = {}
    for err0 in (1e-2, 1e-1, 1.0, 1e1, 1e2, 1e3, -1e3):
        err = _observer_run(err0)
        assert np.all(np.isfinite(err))
        outside = np.flatnonzero(np.abs(err) > tol)
        settle[err0] = 0.0 if outside.size == 0 else (outside[-1] + 1) * 1e-3
        assert np.max(np.abs(err[-500:])) < tol
    print("observer settling times (s) by initial estimation error:", settle)
    assert max(settle.values()) < 0.5
    # fixed time: five decades more initial error cost less than 0.25 s more
    assert settle[1e3] - settle[1e-2] < 0.25
    assert settle[1e3] <= 1.5 * settle[1e2] + 0.05


# --- analytic bounds -------------------------------------------------------------------------

def test_fixed_time_bounds_hand_computed():
    # Gamma = 0.4, q = 3, eta = 5 (Table 3), worked out by hand:
    # Eq. 19: 0.4^(5/3) * 3/(3-5) * ((pi/2)^(-2/3) - (pi/4)^(-2/3))
    t1 = 0.4 ** (5 / 3) * (-1.5) * ((math.pi / 2) ** (-2 / 3) - (math.pi / 4) ** (-2 / 3))
    assert bounds.t1s_bound(0.4) == pytest.approx(t1, rel=1e-14)
    assert bounds.t1s_bound(0.4) == pytest.approx(0.14159, abs=5e-5)
    # Eq. 22: 0.4^(3/5) / (1 - 3/5) * (pi/2)^(2/5)
    assert bounds.t2s_bound(0.4) == pytest.approx(0.4**0.6 / 0.4 * (math.pi / 2) ** 0.4)
    assert bounds.t2s_bound(0.4) == pytest.approx(1.72831, abs=5e-5)
    assert bounds.sliding_time_bound([0.4, 0.4, 0.4]) == pytest.approx(0.14159 + 1.72831,
                                                                      abs=1e-4)
    # Eq. 35 with Phi = 1, gamma = 5/3, K = 5, B = 0.1, beta = 2.5, delta1 = 0
    z1 = 2**1.75 * (5 / 3) * 5
    z2 = math.sqrt(2) * (5 / 3) * 0.1
    assert bounds.reaching_time_bound(5, 0.1, 2.5, 5 / 3, 1.0) == pytest.approx(
        2 / (z1 * 1.5) + 2 / z2)
    assert bounds.reaching_time_bound(5, 0.1, 2.5, 5 / 3, 0.0) == math.inf
    assert bounds.reaching_time_bound(5, 0.1, 2.5, 5 / 3, 1.0, delta1_bound=0.2) == math.inf


def test_exact_sliding_time_matches_quadrature_and_is_below_the_bound():
    g = 0.4
    for e1_0 in (0.05, 0.5, 1.0, 3.0, 1e3):
        x0 = math.atan(e1_0)
        # dt = -dx / (Gamma^(-1/gamma) x^(1/gamma)), gamma piecewise (Eq. 16)
        def rate(x):
            inv_gamma = 5 / 3 if x > math.pi / 4 else 3 / 5
            return g ** (-inv_gamma) * x**inv_gamma
        pts = [math.pi / 4] if x0 > math.pi / 4 else None
        t_quad, _ = quad(lambda x: 1 / rate(x), 0, x0, points=pts, limit=200)
        assert bounds.sliding_time(e1_0, g) == pytest.approx(t_quad, rel=1e-6)
        assert bounds.sliding_time(e1_0, g) <= bounds.sliding_time_bound([g]) + 1e-12


# --- parameters ------------------------------------------------------------------------------

def test_paper_and_equal_gain_sets():
    p = named_params("FxNTSMC", "paper")
    assert (p.q, p.eta, p.Gamma, p.K, p.B, p.beta) == (3, 5, (0.4,) * 3, 5, 0.1, 2.5)
    assert (p.kappa1, p.kappa2, p.omega) == ((18,) * 3, (180,) * 3, (2,) * 3)
    assert named_params("FxNTSMC", "equal-gain").B == pytest.approx(13.1)
    b = named_params("NFTSMC1", "equal-gain")
    assert b == named_params("NFTSMC1", "paper")
    assert b.qbar + b.B == pytest.approx(13.1)
    n2 = named_params("NFTSMC2")
    assert (n2.varphi2, n2.phi2, n2.theta2, n2.sigma2, n2.omega2, n2.K2) == (5, 5, 0.9, 1.2,
                                                                            0.8, 5)
    assert named_params("FxNTSMC", n_dof=6).Gamma == (0.4,) * 6
    assert len(named_params("FxNTSMC", n_dof=6).names()) == 4 * 6 + 7


@pytest.mark.parametrize("cls, kwargs, fragment", [
    (FxNTSMCParams, dict(q=4.0), "FxNTSMC.q = 4 violates the rule: q must be a positive odd"),
    (FxNTSMCParams, dict(eta=5.5), "FxNTSMC.eta"),
    (FxNTSMCParams, dict(q=1.0, eta=5.0), "eta/q = 5/1 violates the rule: 1 < eta/q < 2"),
    (FxNTSMCParams, dict(q=5.0, eta=3.0), "1 < eta/q < 2"),
    (FxNTSMCParams, dict(beta=2.0), "FxNTSMC.beta = 2 violates the rule: beta > 2"),
    (FxNTSMCParams, dict(K=0.0), "FxNTSMC.K"),
    (FxNTSMCParams, dict(Gamma=(0.4, -0.1, 0.4)), r"FxNTSMC.Gamma\[2\]"),
    (FxNTSMCParams, dict(Gamma=(0.4, 0.4)), "same number"),
    (FxNTSMCParams, dict(uncertainty_scale=1.0), "0 <= s < 1"),
    (FxNTSMCParams, dict(B=float("nan")), "FxNTSMC.B must be finite"),
    (NFTSMC1Params, dict(omega1=1.0), "0 < omega1 < 1"),
    (NFTSMC1Params, dict(omega1=0.0), "0 < omega1 < 1"),
    (NFTSMC2Params, dict(omega2=1.5), "0 < omega2 < 1"),
    (NFTSMC2Params, dict(theta2=-1.0), "NFTSMC2.theta2"),
    (NFTSMC2Params, dict(qbar="x"), "NFTSMC2.qbar must be a number"),
])
def test_bad_parameters_name_the_parameter_and_the_rule(cls, kwargs, fragment):
    with pytest.raises(ParameterError, match=fragment):
        cls(**kwargs)


def test_eq28_warning_names_the_bound():
    assert eq28_holds(18, 180, 13.0)          # paper gains, lambda = qbar = 13
    assert eq28_holds(18, 180, 89.0)          # valid up to lambda ~ 89.5
    assert not eq28_holds(18, 180, 90.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        FxNTSMCParams()                       # no warning for the paper's set
    with pytest.warns(ParameterWarning, match=r"kappa1\[\d\], kappa2\[\d\]\) = \(18, 180\).*"
                                             r"Eq. 28 for lambda = 100") as record:
        FxNTSMCParams(lam=100.0)
    assert len(record) == 3  # one message per joint


def test_eq28_is_judged_in_ieee_arithmetic_at_the_float_limits():
    """kappa1**2 that underflows (5e-324) or lam**2 that overflows gives an infinite bound,
    as the FMU's C does, not a ZeroDivisionError/OverflowError (found by the FMU fuzzing)."""
    from controllers.rules import eq28_holds

    assert eq28_holds(5e-324, 180.0, 13.0) is False
    assert eq28_holds(1.0, 1e300, 1e200) is False
    assert eq28_holds(1.0, 1e5, 13.0) is True  # 1/4 + 676 < 1e5: the ordinary case holds
