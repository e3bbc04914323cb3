"""Each law's torque and next state against a second, independent implementation.

The reference here is written directly from the paper in numpy: the nominal model from
pinocchio (not adam), Z = M^-1 formed explicitly, u = -Z^-1 (H + ...) exactly as printed
(Eqs. 30, 37, 38 with the interpretations in the modules' docstrings), and the observer
(Eq. 24) with Z u + A computed from u. Parameters are random and unequal per joint, so a
mix-up of parameter order or of joints cannot hide behind Table 3's equal values.
"""

from __future__ import annotations

import warnings

import numpy as np
import pinocchio as pin
import pytest

from controllers import build_law
from controllers.params import FxNTSMCParams, NFTSMC1Params, NFTSMC2Params
from plant._common import load_pinocchio


def sig(x, a):
    return np.abs(x) ** a * np.sign(x)


class Nominal:
    def __init__(self, urdf_text: str, s: float):
        self.model = load_pinocchio(urdf_text)
        self.data = self.model.createData()
        self.k = 1.0 - s

    def terms(self, q, dq):
        m = pin.crba(self.model, self.data, q)
        m = np.triu(m) + np.triu(m, 1).T
        g = pin.computeGeneralizedGravity(self.model, self.data, q)
        c = pin.nonLinearEffects(self.model, self.data, q, dq) - g
        return self.k * m, self.k * c, self.k * g


def ref_fxntsmc(nom, x, q, dq, qd, dqd, ddqd, h, p: FxNTSMCParams):
    n = len(q)
    v2h, dh = x[:n], x[n:]
    m, c, g = nom.terms(q, dq)
    z = np.linalg.inv(m)
    a = -z @ (c + g)
    big_h = a - ddqd
    e1, e2 = q - qd, dq - dqd
    gam = np.where(np.abs(e1) > 1, p.q / p.eta, p.eta / p.q)
    gam_gain = np.array(p.Gamma)
    s = (1 + e1**2) ** gam * np.arctan(e1) + gam_gain * sig(e2, gam)
    f = ((1 + e1**2) ** (gam - 1) / (gam_gain * gam) * (1 + 2 * gam * e1 * np.arctan(e1))
         * sig(e2, 2 - gam))
    with np.errstate(divide="ignore"):
        phi = gam_gain * np.abs(e2) ** (gam - 1)  # may be inf at e2 = 0 (gamma < 1)
    sign_phi_s = np.sign(np.where(np.isinf(phi), 1.0, phi)) * np.sign(s)
    u = -np.linalg.solve(z, big_h + f + dh) - np.linalg.solve(
        z, p.K * sig(s, p.beta) + p.B * sign_phi_s)
    d0 = v2h - dq
    k1, k2, om = np.array(p.kappa1), np.array(p.kappa2), np.array(p.omega)
    psi1 = sig(d0, 0.5) + om * sig(d0, 1.5)
    psi2 = 0.5 * np.sign(d0) + 2 * om * d0 + 1.5 * om**2 * sig(d0, 2)
    v2n = v2h + h * (z @ u + a + dh - k1 * psi1)
    dn = dh - h * k2 * psi2
    return u, np.concatenate([v2n, dn]), s


def ref_nftsmc1(nom, q, dq, qd, dqd, ddqd, p: NFTSMC1Params):
    m, c, g = nom.terms(q, dq)
    z = np.linalg.inv(m)
    big_h = -z @ (c + g) - ddqd
    e, de = q - qd, dq - dqd
    s = de + p.varphi1 * e + p.phi1 * sig(e, p.omega1)
    x = ((p.varphi1 + p.phi1 * p.omega1 * np.maximum(np.abs(e), p.e_min) ** (p.omega1 - 1)) * de
         + p.K1 * s + (p.qbar + p.B) * np.sign(s))
    return -np.linalg.solve(z, big_h + x), s


def ref_nftsmc2(nom, q, dq, qd, dqd, ddqd, p: NFTSMC2Params):
    m, c, g = nom.terms(q, dq)
    z = np.linalg.inv(m)
    big_h = -z @ (c + g) - ddqd
    e, de = q - qd, dq - dqd
    ae = np.abs(e)
    eps2 = (p.phi2 / p.varphi2) ** (1 / (1 - p.omega2))
    e_lin = np.exp(-p.theta2 * (ae - eps2))
    e_pow = np.exp(p.sigma2 * (ae - eps2))
    lin = 2 * p.varphi2 / (1 + e_lin)
    powg = 2 * p.phi2 / (1 + e_pow)
    s = de + lin * e + powg * sig(e, p.omega2)
    x = (lin * de
         + 2 * p.varphi2 * p.theta2 * de * np.sign(e) * e_lin / (1 + e_lin) ** 2 * e
         + 2 * p.phi2 * p.omega2 / (1 + e_pow) * np.maximum(ae, p.e_min) ** (p.omega2 - 1) * de
         - 2 * p.phi2 * p.sigma2 * de * e_pow / (1 + e_pow) ** 2 * ae**p.omega2
         + p.K2 * s + (p.qbar + p.B) * np.sign(s))
    return -np.linalg.solve(z, big_h + x), s


def _random_params(law: str, rng):
    u = rng.uniform
    if law == "FxNTSMC":
        q, eta = [(3, 5), (5, 7), (7, 9), (7, 11)][rng.integers(4)]
        return FxNTSMCParams(q=q, eta=eta, Gamma=tuple(u(0.1, 2, 3)), K=u(1, 9), B=u(0.05, 3),
                             beta=u(2.1, 4), kappa1=tuple(u(5, 30, 3)),
                             kappa2=tuple(u(50, 400, 3)), omega=tuple(u(0.5, 3, 3)),
                             uncertainty_scale=u(0, 0.5))
    if law == "NFTSMC1":
        return NFTSMC1Params(varphi1=u(1, 9), phi1=u(1, 9), omega1=u(0.2, 0.95), K1=u(1, 9),
                             qbar=u(1, 20), B=u(0.05, 3), uncertainty_scale=u(0, 0.5))
    return NFTSMC2Params(varphi2=u(1, 9), phi2=u(1, 9), theta2=u(0.3, 3), sigma2=u(0.3, 3),
                         omega2=u(0.2, 0.95), K2=u(1, 9), qbar=u(1, 20), B=u(0.05, 3),
                         uncertainty_scale=u(0, 0.5))


@pytest.mark.parametrize("law", ["FxNTSMC", "NFTSMC1", "NFTSMC2"])
@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_law_equals_an_independent_numpy_implementation(law, arm3_urdf_text):
    lf = build_law(law, arm3_urdf_text)
    rng = np.random.default_rng(11)
    worst_tau = worst_x = worst_s = 0.0
    skipped = 0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # random observer gains may leave Eq. 28's set
        cases = [_random_params(law, rng) for _ in range(60)]
    for i, p in enumerate(cases):
        nom = Nominal(arm3_urdf_text, p.uncertainty_scale)
        q = rng.uniform(-3, 3, 3)
        qd = q - rng.choice([-1, 1], 3) * rng.uniform(0.01, 2.5, 3)
        if i % 9 == 0:
            qd[0] = q[0] - 1.0  # |e1| = 1 exactly
        dq = rng.uniform(-3, 3, 3)
        dqd = dq - rng.uniform(-2, 2, 3)
        if i % 7 == 0:
            dqd = dq.copy()  # e2 = 0 exactly
        ddqd = rng.uniform(-5, 5, 3)
        theta = np.array(p.to_vector())
        if law == "FxNTSMC":
            x = np.concatenate([dq + rng.uniform(-0.5, 0.5, 3), rng.uniform(-5, 5, 3)])
            x_next, tau, diag = lf.step(x, q, dq, qd, dqd, ddqd, 0.0, 1e-3, theta)
            u, xr, s = ref_fxntsmc(nom, x, q, dq, qd, dqd, ddqd, 1e-3, p)
            worst_x = max(worst_x, float(np.max(np.abs(np.ravel(x_next) - xr))
                                         / max(1.0, np.max(np.abs(xr)))))
        else:
            _, tau, diag = lf.step(np.zeros(0), q, dq, qd, dqd, ddqd, 0.0, 1e-3, theta)
            u, s = (ref_nftsmc1 if law == "NFTSMC1" else ref_nftsmc2)(nom, q, dq, qd, dqd, ddqd,
                                                                      p)
        if not np.all(np.isfinite(u)):
            # the printed formula overflows (exp of a huge eps2 for omega2 near 1); ours
            # does not (logistic form) -- such a case cannot be compared, only counted
            skipped += 1
            assert np.all(np.isfinite(np.ravel(tau)))
            continue
        worst_tau = max(worst_tau, float(np.max(np.abs(np.ravel(tau) - u)) / np.max(np.abs(u))))
        worst_s = max(worst_s, float(np.max(np.abs(np.ravel(diag)[:3] - s))
                                     / max(1.0, np.max(np.abs(s)))))
    print(f"{law}: worst relative differences tau {worst_tau:.2e}, x_next {worst_x:.2e}, "
          f"s {worst_s:.2e}; {skipped} of {len(cases)} cases not comparable")
    assert skipped <= len(cases) // 10
    assert worst_tau < 1e-9 and worst_x < 1e-9 and worst_s < 1e-12


def test_at_rest_on_the_reference_the_law_is_scaled_gravity_compensation(arm3_urdf_text):
    """e = 0, dq = 0, perfect observer: every law reduces to tau = (1 - s) G(q)."""
    model = load_pinocchio(arm3_urdf_text)
    data = model.createData()
    rng = np.random.default_rng(3)
    for law in ("FxNTSMC", "NFTSMC1", "NFTSMC2"):
        lf = build_law(law, arm3_urdf_text)
        for s_unc in (0.0, 0.2):
            p = {"FxNTSMC": FxNTSMCParams, "NFTSMC1": NFTSMC1Params,
                 "NFTSMC2": NFTSMC2Params}[law](uncertainty_scale=s_unc)
            q = rng.uniform(-2, 2, 3)
            zero = np.zeros(3)
            x = np.zeros(lf.nx)
            _, tau, _ = lf.step(x, q, zero, q, zero, zero, 0.0, 1e-3, np.array(p.to_vector()))
            g = pin.computeGeneralizedGravity(model, data, q)
            assert np.allclose(np.ravel(tau), (1 - s_unc) * g, rtol=1e-12, atol=1e-12), law
