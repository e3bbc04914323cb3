"""The control laws (the paper's three, and computed-torque control) and the observer,
written once as CasADi step functions.

    build_law("FxNTSMC", urdf_text) -> LawFunctions   (see controllers.common)
    named_params("FxNTSMC", "paper", n_dof=3)         (see controllers.params)
"""

from __future__ import annotations

from functools import lru_cache
from typing import TYPE_CHECKING

from controllers.params import (
    PARAM_CLASSES,
    PARAM_SETS,
    LawParams,
    ParameterError,
    ParameterWarning,
    named_params,
)

if TYPE_CHECKING:
    from controllers.common import LawFunctions


def __getattr__(name: str):
    if name == "LAWS":  # read at each use, so a law registered later is listed
        from controllers import params

        return params.LAWS
    # `from controllers import LawFunctions` without importing CasADi for every user of
    # LAWS / PARAM_SETS (the command line's choices, the scenario's checks)
    if name == "LawFunctions":
        from controllers.common import LawFunctions

        return LawFunctions
    raise AttributeError(f"module 'controllers' has no attribute {name!r}")


@lru_cache(maxsize=16)
def _build(law: str, urdf_text: str, gravity_mps2: float) -> LawFunctions:
    import importlib

    from controllers.nominal import NominalModel

    nominal = NominalModel.from_urdf(urdf_text, gravity_mps2=gravity_mps2)
    return importlib.import_module(PARAM_CLASSES[law].module).build(nominal)


def build_law(law: str, urdf_text: str, *, gravity_mps2: float | None = None) -> LawFunctions:
    """The law's CasADi functions for the arm described by `urdf_text` (cached).

    gravity_mps2: the robot's g (m/s^2; callers pass `SerialArm.gravity_mps2`); None means
    `controllers.nominal.DEFAULT_GRAVITY_MPS2`, which a test holds equal to the plants'."""
    if law not in PARAM_CLASSES:
        raise ParameterError(f"unknown law {law!r}; choose one of {list(PARAM_CLASSES)}")
    if gravity_mps2 is None:
        from controllers.nominal import DEFAULT_GRAVITY_MPS2

        gravity_mps2 = DEFAULT_GRAVITY_MPS2
    return _build(law, urdf_text, float(gravity_mps2))


__all__ = [
    "LAWS", "PARAM_CLASSES", "PARAM_SETS", "LawFunctions", "LawParams", "ParameterError",
    "ParameterWarning", "build_law", "named_params",
]
