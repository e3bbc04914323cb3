"""What both plants share: argument checks, the pinocchio model, the step record."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pinocchio as pin

from plant.robot import GRAVITY_MPS2

# f(t, q, dq) -> f_r + tau_d (N m); the plant applies tau - f(t, q, dq).
Disturbance = Callable[[float, np.ndarray, np.ndarray], np.ndarray]


class PlantInputError(ValueError):
    """A value given to a plant that it cannot integrate."""


def load_pinocchio(urdf: str | Path, gravity_mps2: float = GRAVITY_MPS2) -> pin.Model:
    """A fixed-base pinocchio model from a URDF path or URDF text, gravity along -z."""
    text = str(urdf)
    if not text.lstrip().startswith("<"):
        text = Path(urdf).read_text(encoding="utf-8")
    model = pin.buildModelFromXML(text)
    model.gravity.linear = np.array([0.0, 0.0, -float(gravity_mps2)])
    return model


def check_vector(name: str, value, n: int) -> np.ndarray:
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.shape != (n,):
        raise PlantInputError(f"{name} must have {n} entries, got shape {np.shape(value)}")
    bad = ~np.isfinite(arr)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise PlantInputError(f"{name}[{i + 1}] is {float(arr[i])}: every entry must be finite")
    return arr


def check_step(h: float, substeps: int) -> tuple[float, int]:
    try:
        h = float(h)
    except (TypeError, ValueError) as exc:
        raise PlantInputError(f"step h must be a number of seconds, got {h!r}") from exc
    if not math.isfinite(h) or h <= 0.0:
        raise PlantInputError(f"step h must be finite and > 0 s, got {h!r}")
    if isinstance(substeps, bool) or int(substeps) != substeps or int(substeps) < 1:
        raise PlantInputError(f"substeps must be an integer >= 1, got {substeps!r}")
    return h, int(substeps)


class JointState:
    """The plants' `q` (rad) and `dq` (rad/s), shape (n,): copies, so that a caller cannot
    change the state behind the plant's back."""

    _q: np.ndarray
    _dq: np.ndarray

    @property
    def q(self) -> np.ndarray:
        return self._q.copy()

    @property
    def dq(self) -> np.ndarray:
        return self._dq.copy()
