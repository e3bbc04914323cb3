"""The three control laws and the observer, written once as CasADi step functions.

    build_law("FxNTSMC", urdf_text) -> LawFunctions   (see controllers.common)
    named_params("FxNTSMC", "paper", n_dof=3)         (see controllers.params)
"""

from __future__ import annotations

from functools import lru_cache

from controllers.common import LawFunctions
from controllers.params import (
    PARAM_CLASSES,
    PARAM_SETS,
    LawParams,
    ParameterError,
    ParameterWarning,
    named_params,
)

LAWS = ("FxNTSMC", "NFTSMC1", "NFTSMC2")


@lru_cache(maxsize=16)
def _build(law: str, urdf_text: str, gravity_mps2: float) -> LawFunctions:
    from controllers import fxntsmc, nftsmc1, nftsmc2
    from controllers.nominal import NominalModel

    nominal = NominalModel.from_urdf(urdf_text, gravity_mps2=gravity_mps2)
    module = {"FxNTSMC": fxntsmc, "NFTSMC1": nftsmc1, "NFTSMC2": nftsmc2}[law]
    return module.build(nominal)


def build_law(law: str, urdf_text: str, *, gravity_mps2: float = 9.81) -> LawFunctions:
    """The law's CasADi functions for the arm described by `urdf_text` (cached)."""
    if law not in LAWS:
        raise ParameterError(f"unknown law {law!r}; choose one of {list(LAWS)}")
    return _build(law, urdf_text, float(gravity_mps2))


__all__ = [
    "LAWS", "PARAM_CLASSES", "PARAM_SETS", "LawFunctions", "LawParams", "ParameterError",
    "ParameterWarning", "build_law", "named_params",
]
