"""The paper's published numbers, as printed (Table 4: RMSE over [2, 20] s)."""

from __future__ import annotations

TABLE4_COLUMNS = ("rmse_ex", "rmse_ey", "rmse_ez", "rmse_e1", "rmse_e2", "rmse_e3")
TABLE4_UNITS = ("m", "m", "m", "rad", "rad", "rad")

# As printed, e.g. "0.9 x 10^-3" -> 0.9e-3. The e_x values of both baselines (0.624 m) are
# inconsistent with their e_y, e_z and joint errors (a 0.6 m error along x with sub-mm
# errors along y, z and sub-mrad joint errors is not possible on this arm).
TABLE4 = {
    "NFTSMC1": (0.6241, 0.9e-3, 0.1e-3, 0.11e-2, 0.3e-3, 0.7e-3),
    "NFTSMC2": (0.6240, 0.3e-3, 0.1e-3, 0.3744e-3, 0.1582e-3, 0.3310e-3),
    "FxNTSMC": (0.0753e-7, 0.1363e-7, 0.1553e-7, 0.1595e-7, 0.1597e-7, 0.1476e-7),
}
