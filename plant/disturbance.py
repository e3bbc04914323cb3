"""The paper's friction and external torque (Section 4), one function of (t, q, dq).

For joint i (N m):
    f_ri(dq_i) + tau_di(t) = 0.1 sign(dq_i) + 2 dq_i + a_i sin(10 t - 20) dq_i + c_i q_i^3
with a = (2.5, 2.3, 3.5) and c = (-2.2, -4.2, 3.2). The plant applies
    tau_applied = tau - scale * (f_r + tau_d),
which is Eq. (1) with the disturbance moved to the right-hand side. sign(0) = 0, as the
paper defines it (Section 2.2). The printed terms are odd in dq except the q^3 term,
which the paper lists under tau_d although it depends on the position: we keep it as printed.

For arms with other than three joints the same per-joint form applies with coefficient
vectors given explicitly (`PaperDisturbance(coulomb=..., ...)`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PaperDisturbance:
    """Friction + external torque of Section 4, scaled by `scale` (1 = the paper).

    Coefficients are per joint; `__call__(t, q, dq)` returns f_r + tau_d (N m), shape (n,).
    """

    coulomb_nm: tuple[float, ...] = (0.1, 0.1, 0.1)
    viscous_nms: tuple[float, ...] = (2.0, 2.0, 2.0)
    modulated_nms: tuple[float, ...] = (2.5, 2.3, 3.5)
    cubic_nm: tuple[float, ...] = (-2.2, -4.2, 3.2)
    omega_rps: float = 10.0
    phase_rad: float = -20.0
    scale: float = 1.0

    def __post_init__(self) -> None:
        n = len(self.coulomb_nm)
        for name in ("viscous_nms", "modulated_nms", "cubic_nm"):
            if len(getattr(self, name)) != n:
                raise ValueError(
                    f"disturbance coefficient {name} has {len(getattr(self, name))} entries, "
                    f"coulomb_nm has {n}: one per joint is needed"
                )
        for name in ("coulomb_nm", "viscous_nms", "modulated_nms", "cubic_nm"):
            vals = tuple(float(v) for v in getattr(self, name))
            if not all(math.isfinite(v) for v in vals):
                raise ValueError(f"disturbance coefficient {name} must be finite, got {vals}")
            object.__setattr__(self, name, vals)
        for name in ("omega_rps", "phase_rad", "scale"):
            v = float(getattr(self, name))
            if not math.isfinite(v):
                raise ValueError(f"disturbance {name} must be finite, got {v}")
            object.__setattr__(self, name, v)
        if self.scale < 0.0:
            raise ValueError(f"disturbance scale must be >= 0, got {self.scale}")
        # Arrays for the hot path (the dataclass fields stay hashable tuples).
        object.__setattr__(self, "_c", np.array(self.coulomb_nm))
        object.__setattr__(self, "_v", np.array(self.viscous_nms))
        object.__setattr__(self, "_m", np.array(self.modulated_nms))
        object.__setattr__(self, "_k", np.array(self.cubic_nm))

    @property
    def n_dof(self) -> int:
        return len(self.coulomb_nm)

    def values(self, t: float, q, dq) -> list[float]:
        """f_r + tau_d as a list, for sequences of Python floats (the plants' hot path)."""
        s = math.sin(self.omega_rps * t + self.phase_rad)
        k = self.scale
        out = []
        for i in range(len(q)):
            v = dq[i]
            sgn = 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)
            qi = q[i]
            out.append(k * (self.coulomb_nm[i] * sgn + (self.viscous_nms[i]
                            + self.modulated_nms[i] * s) * v + self.cubic_nm[i] * qi * qi * qi))
        return out

    def applied(self, t: float, q: np.ndarray, dq: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """tau - self(t, q, dq) (N m) for float arrays of shape (n,), bit for bit: the same
        operations in the same order per element, on Python floats (the cube by pow, as
        numpy's `q**3`), about 3x faster than the arrays for n = 3 (the reference plant's
        RK4 calls it four times per substep; tests/test_plants.py compares the two)."""
        s = math.sin(self.omega_rps * t + self.phase_rad)
        k = self.scale
        out = []
        for c, v, m, cube, qi, x, ti in zip(self.coulomb_nm, self.viscous_nms,
                                            self.modulated_nms, self.cubic_nm, q.tolist(),
                                            dq.tolist(), tau.tolist(), strict=True):
            # np.sign: -1, 0 (also for -0.0), 1, and NaN for NaN
            sgn = 1.0 if x > 0.0 else (-1.0 if x < 0.0 else (0.0 if x == 0.0 else x))
            try:
                q3 = qi ** 3
            except OverflowError:  # numpy gives inf there (a diverging run stays one)
                q3 = math.copysign(math.inf, qi)
            out.append(ti - k * (c * sgn + (v + m * s) * x + cube * q3))
        return np.array(out)

    def __call__(self, t: float, q, dq) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        dq = np.asarray(dq, dtype=float)
        if q.shape != (self.n_dof,) or dq.shape != (self.n_dof,):
            raise ValueError(
                f"disturbance expects q and dq of shape ({self.n_dof},), got {q.shape}, {dq.shape}"
            )
        s = math.sin(self.omega_rps * t + self.phase_rad)
        d = self._c * np.sign(dq) + (self._v + self._m * s) * dq + self._k * q**3
        return self.scale * d


def paper_disturbance(scale: float = 1.0) -> PaperDisturbance:
    """The Section 4 disturbance for the 3-DOF arm, times `scale`."""
    return PaperDisturbance(scale=scale)


def no_disturbance(n_dof: int) -> PaperDisturbance:
    """A disturbance that is identically zero (for open-loop checks)."""
    z = (0.0,) * n_dof
    return PaperDisturbance(z, z, z, z, scale=0.0)


def with_factors(dist: PaperDisturbance, *, friction=None, tau_ext=None,
                 phase_offset_rad: float = 0.0) -> PaperDisturbance:
    """`dist` with per-joint factors: `friction` on f_r (Coulomb and viscous), `tau_ext` on
    tau_d (the modulated and the cubic term), and `phase_offset_rad` added to tau_d's phase
    (a Monte Carlo sample's friction and external torque). None (and 0) change nothing: the
    coefficients stay the same floats. Factors are finite and >= 0, one per joint."""
    n = dist.n_dof

    def factors(name: str, value) -> tuple[float, ...] | None:
        if value is None:
            return None
        vals = tuple(float(v) for v in value)
        if len(vals) != n:
            raise ValueError(f"disturbance {name} factors: {len(vals)} given, one per joint "
                             f"({n}) is needed")
        if not all(math.isfinite(v) and v >= 0.0 for v in vals):
            raise ValueError(f"disturbance {name} factors must be finite and >= 0, got {vals}")
        return vals

    fr, te = factors("friction", friction), factors("tau_ext", tau_ext)
    off = float(phase_offset_rad)
    if not math.isfinite(off):
        raise ValueError(f"disturbance phase offset must be finite, got {phase_offset_rad!r}")

    def times(coef, f):
        return coef if f is None else tuple(c * k for c, k in zip(coef, f, strict=True))

    return PaperDisturbance(
        coulomb_nm=times(dist.coulomb_nm, fr), viscous_nms=times(dist.viscous_nms, fr),
        modulated_nms=times(dist.modulated_nms, te), cubic_nm=times(dist.cubic_nm, te),
        omega_rps=dist.omega_rps, phase_rad=dist.phase_rad + off if off else dist.phase_rad,
        scale=dist.scale)
