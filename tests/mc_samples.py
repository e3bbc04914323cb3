"""Synthetic Monte Carlo sample files, as the study's jobs write them (the file contract of
results/monte_carlo/<law>/<params>/sample<i:05d>.json), for the Monte Carlo tests."""

from __future__ import annotations

import json
import math
from pathlib import Path

LAWS = ("FxNTSMC", "NFTSMC1", "NFTSMC2")
LEVEL = {"FxNTSMC": 1e-6, "NFTSMC1": 1e-4, "NFTSMC2": 3e-5}


def drawn_of(i: int) -> dict[str, float]:
    """Deterministic draws: payload_kg drives the RMSE, the rest barely does."""
    return {"mass_rel_1": 0.1 * math.sin(1.7 * i), "mass_rel_2": 0.1 * math.cos(2.3 * i),
            "payload_kg": 0.5 * ((7 * i) % 11) / 10, "ic_offset_rad_1": 0.01 * ((3 * i) % 5)}


def metrics(law: str, pset: str, drawn: dict, *, status: str = "completed",
            never: tuple[int, ...] = (), n: int = 3, level: float | None = None) -> dict:
    done = status == "completed"
    level = LEVEL[law] if level is None else level
    base = level * math.exp(2.0 * drawn["payload_kg"]) * (1 + 0.01 * drawn["mass_rel_1"])
    m = {"law": law, "params": pset, "ic": "paper", "scale": 0.2, "status": status,
         "reason": "" if done else "|dq| = 1.2e3 rad/s exceeds max_velocity_rps",
         "initial_error": [0.1 * j for j in range(1, n + 1)],
         "sliding_bound_s": 1.87 if law == "FxNTSMC" else None}
    for a, f in (("x", 1.0), ("y", 2.0), ("z", 0.5)):
        m[f"rmse_e{a}"] = f * base if done else None
    for j in range(1, n + 1):
        m[f"rmse_e{j}"] = base * j if done else None
    if done:
        m["settle_s"] = [None if j in never else 1.0 + 0.5 * j + drawn["payload_kg"]
                         for j in range(1, n + 1)]
        m["peak_tau"] = [100.0 * j for j in range(1, n + 1)]
        m["chattering"] = [10.0 * j + drawn["payload_kg"] for j in range(1, n + 1)]
        m["observer_rmse"] = [0.01 * j for j in range(1, n + 1)] if law == "FxNTSMC" else None
        m["window_s"] = [2.0, 20.0]
    else:
        m.update(settle_s=None, peak_tau=None, chattering=None, observer_rmse=None,
                 window_s=None)
    return m


def sample(law: str, pset: str, i: int, **kw) -> dict:
    drawn = kw.pop("drawn", None) or drawn_of(i)
    return {"law": law, "params": pset, "sample": i, "seed": 1234,
            "uncertainty_scale": 0.2, "drawn": drawn,
            "perturbation_size": math.sqrt(sum(v * v for v in drawn.values())),
            "metrics": metrics(law, pset, drawn, **kw)}


def write(root: Path, s: dict) -> Path:
    path = (root / "results/monte_carlo" / s["law"] / s["params"]
            / f"sample{s['sample']:05d}.json")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(s, indent=1))
    return path


def write_study(root: Path, n: int = 12, pset: str = "paper", laws=LAWS,
                special: dict | None = None) -> list[Path]:
    """n samples per law; `special` maps (law, i) to keyword arguments of `metrics`
    (status="diverged", never=(2,), level=...)."""
    special = special or {}
    return [write(root, sample(law, pset, i, **special.get((law, i), {})))
            for law in laws for i in range(n)]
