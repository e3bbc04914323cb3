"""CTC, computed-torque control: the classical reference (not in the paper).

Signals (per joint, vectors of n): e1 = q - q_d (rad), e2 = dq - dq_d (rad/s).
    a_cmd = ddq_d - K_d e2 - K_p e1,        tau = M^ a_cmd + C^ dq + G^
with the same nominal model M^ = (1-s)M, C^ = (1-s)C, G^ = (1-s)G as the other laws. On the
nominal plant (s = 0, no disturbance) ddq = a_cmd, so the error obeys
    de2/dt + K_d e2 + K_p e1 = 0,
which is the linear error dynamics dde + K_d de + K_p e = 0 (e = q - q_d; the issue's
"+ K_d de + K_p e" is the same law written with e = q_d - q). No internal state, no
switching term: with s > 0 nothing rejects the model error, which is what the comparison
with the sliding-mode laws shows. Parameters: `controllers.params.CTCParams`.

Diagnostics in the baselines' layout (s[i], a_cmd[i]): s = e2 + (K_p/K_d) e1, the filtered
error the law acts on (a_cmd = ddq_d - K_d s), so ds/dt = de2/dt + R with R = (K_p/K_d) e2
(D = 1), the same derivative check as the baselines' surfaces.
"""

from __future__ import annotations

from controllers.common import LawFunctions, build_stateless
from controllers.params import CTCParams

LAW = "CTC"


def _surface(e1, e2, p):
    return e2 + (p["Kp"] / p["Kd"]) * e1


def _rate_term(e1, e2, p):
    return (p["Kp"] / p["Kd"]) * e2


def _command(ddq_d, e1, e2, s, p):
    return ddq_d - p["Kd"] * e2 - p["Kp"] * e1


def build(nominal) -> LawFunctions:
    return build_stateless(LAW, nominal, CTCParams, _surface, _rate_term, _command)
