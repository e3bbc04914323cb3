"""The report's animation: every registered law's arm, overlaid, moving along the reference.

    anim = arm_animation({"FxNTSMC": path, ...}, pset="paper")   # None if no frames at all
    html = anim["svg_strip"]     # still frames for readers without JavaScript

Read from each recording's ``/tf`` link frames (`cosim.recording.robot.read_frames`; no
kinematics here): the link origins composed into the world frame, decimated to `RATE_HZ`,
projected once onto a fixed oblique view (so the page draws 2-D polylines) and rounded to
0.1 mm, which keeps a 20 s run of three laws near 100 kB of embedded JSON. The reference is
the tool-point reference recorded on ``/ee`` (``x_d``).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Final

import numpy as np

from reports.figures import ALPHA, COLORS, DRAW_ORDER, WIDTH

RATE_HZ: Final = 25.0
STILL_TIMES_S: Final = (0.0, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0)
_AZIMUTH_DEG: Final = -55.0
_ELEVATION_DEG: Final = 22.0
_REF_POINTS: Final = 400
# Dash patterns per law, in units of the arm's line width (SVG stroke-dasharray): NFTSMC1
# and NFTSMC2 follow nearly the same path, so NFTSMC1 is drawn wide and translucent and
# NFTSMC2 dashed on top of it; both stay visible where they coincide.
DASHES: Final = {"NFTSMC2": (2.5, 1.5)}


def arm_style(law: str) -> dict[str, Any]:
    """How `law`'s arm is drawn: {"color", "width" (x the base width), "opacity",
    "dash" (dash pattern in widths; empty: solid)}, shared by the page and the clip."""
    return {"color": COLORS.get(law, "#000"), "width": WIDTH.get(law, 1.0),
            "opacity": ALPHA.get(law, 0.85), "dash": list(DASHES.get(law, ()))}


def _view(points: np.ndarray) -> np.ndarray:
    """(..., 3) world points [m] -> (..., 2) view coordinates [m]: azimuth about z, then
    elevation; u to the right, v up."""
    az, el = math.radians(_AZIMUTH_DEG), math.radians(_ELEVATION_DEG)
    x, y, z = np.moveaxis(points, -1, 0)
    u = math.cos(az) * x - math.sin(az) * y
    depth = math.sin(az) * x + math.cos(az) * y
    v = math.cos(el) * z - math.sin(el) * depth
    return np.stack([u, v], -1)


def arm_animation(mcaps: Mapping[str, str | Path], pset: str) -> dict[str, Any] | None:
    """The animation data of one parameter set; ``mcaps``: law -> recording.

    Returns None when no recording has frames (older files); otherwise a dict with
    ``id``, ``pset``, ``json`` (the embedded data: times, per-law 2-D link polylines, the
    reference, the view box), ``laws`` (law, colour), ``absent`` (laws without frames) and
    ``svg_strip`` (the still frames at `STILL_TIMES_S` as inline SVG).
    """
    from cosim.recording import read_run
    from cosim.recording.robot import read_frames

    arms: dict[str, np.ndarray] = {}
    times: dict[str, np.ndarray] = {}
    absent: list[str] = []
    ref = None
    for law in sorted(mcaps, key=lambda k: DRAW_ORDER.index(k) if k in DRAW_ORDER else 9):
        frames = read_frames(mcaps[law])
        if frames is None:
            absent.append(law)
            continue
        step = float(np.median(np.diff(frames.t))) if frames.t.size > 1 else 1.0
        stride = max(1, int(round(1.0 / (RATE_HZ * step))))
        arms[law] = _view(frames.world_positions()[::stride])
        times[law] = frames.t[::stride]
        if ref is None:
            ee = read_run(mcaps[law], ["/ee"])["/ee"]
            x_d = ee[["x_d[1]", "x_d[2]", "x_d[3]"]].to_numpy()
            ref_stride = max(1, len(x_d) // _REF_POINTS)  # a smooth curve: a few hundred
            ref = _view(x_d[::ref_stride])
    if not arms:
        return None
    K = min(len(t) for t in times.values())  # a diverged run stops early: the shortest
    t = next(iter(times.values()))[:K]
    every = np.concatenate([a[:K].reshape(-1, 2) for a in arms.values()] + [ref])
    lo, hi = every.min(axis=0), every.max(axis=0)
    pad = 0.08 * float(max(hi - lo))
    box = [float(lo[0] - pad), float(-(hi[1] + pad)), float(hi[0] - lo[0] + 2 * pad),
           float(hi[1] - lo[1] + 2 * pad)]  # SVG's y points down: v -> -y

    def q(a: np.ndarray) -> list:
        return np.round(a * np.array([1.0, -1.0]), 4).tolist()

    data = {"t": np.round(t, 3).tolist(), "box": [round(b, 4) for b in box], "ref": q(ref),
            "arms": {law: q(a[:K]) for law, a in arms.items()},
            "colors": {law: COLORS.get(law, "#000") for law in arms},
            "styles": {law: arm_style(law) for law in arms}}
    laws = [{"law": law, **arm_style(law)} for law in arms]
    return {"id": f"anim-{pset}", "pset": pset, "json": json.dumps(data, separators=(",", ":")),
            "laws": laws, "absent": absent, "svg_strip": _still_strip(data),
            "duration_s": float(t[-1]) if len(t) else 0.0}


def _polyline(points: list, color: str, width: float, extra: str = "") -> str:
    pts = " ".join(f"{x:.4f},{y:.4f}" for x, y in points)
    return (f'<polyline points="{pts}" fill="none" stroke="{color}" '
            f'stroke-width="{width:.4f}" stroke-linejoin="round" {extra}/>')


def _still_strip(data: dict) -> str:
    """Small multiples of the arms at `STILL_TIMES_S` (those within the run), inline SVG."""
    t = np.asarray(data["t"])
    box = data["box"]
    w = 0.006 * box[2]
    cells = []
    for ts in STILL_TIMES_S:
        if t.size == 0 or ts > t[-1] + 1e-9:
            continue
        k = int(np.argmin(np.abs(t - ts)))
        parts = [_polyline(data["ref"][::2], "#999", w * 0.6)]
        for law, arm in data["arms"].items():
            st = data["styles"][law]
            width = w * 1.6 * st["width"]
            dash = (f' stroke-dasharray="{" ".join(f"{d * width:.4f}" for d in st["dash"])}"'
                    if st["dash"] else "")
            parts.append(_polyline(arm[k], st["color"], width,
                                   f'stroke-opacity="{st["opacity"]}"{dash}'))
        cells.append(
            f'<figure class="still"><svg viewBox="{" ".join(f"{b:.4f}" for b in box)}" '
            f'width="150" height="{150 * box[3] / box[2]:.0f}" role="img" '
            f'aria-label="arms at t = {t[k]:g} s">{"".join(parts)}</svg>'
            f"<figcaption>t = {t[k]:g} s</figcaption></figure>")
    return "".join(cells)
