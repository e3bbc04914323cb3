"""A short clip of the paper case for slides and the README: the laws' arms, overlaid,
along the reference, as an animated GIF (matplotlib's animation writer through Pillow, which
matplotlib already depends on).

The frames are those of the report's animation (`reports.animation.arm_animation`: the
recordings' /tf link frames, the same oblique view, the same line styles: NFTSMC1 wide and
translucent under NFTSMC2's dashes, since the two nearly coincide); the clip shows the whole
run by default (`clip_s`: its first seconds only, e.g. the transient) at `FPS` frames per
second, in real time.
"""

from __future__ import annotations

import json
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Final

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.animation import FuncAnimation, PillowWriter  # noqa: E402

from filerules import atomic_write_bytes  # noqa: E402
from reports.animation import arm_animation  # noqa: E402

CLIP_S: Final = None  # the whole run; a number: its first CLIP_S seconds
FPS: Final = 12.5  # 25 Hz frames, every second one: real time
TRAIL_S: Final = 2.0


def paper_clip(mcaps: Mapping[str, str | Path], out_gif: str | Path, pset: str = "paper",
               clip_s: float | None = CLIP_S, fps: float = FPS) -> Path:
    """Write the clip of ``mcaps`` (law -> recording) to ``out_gif``, atomically.

    Raises ValueError when no recording has link frames (nothing to show)."""
    anim = arm_animation(mcaps, pset)
    if anim is None:
        raise ValueError(f"no recording of {sorted(mcaps)} has link frames (/tf): no clip")
    data = json.loads(anim["json"])
    t = np.asarray(data["t"])
    step = float(np.diff(t).mean()) if t.size > 1 else 1.0
    every = max(1, int(round(1.0 / (fps * step))))
    end = float(t[-1]) if clip_s is None else float(clip_s)
    ks = np.flatnonzero(t <= end + 1e-9)[::every]
    trail_n = int(round(TRAIL_S / step))
    x0, y0, w, h = data["box"]
    fig, ax = plt.subplots(figsize=(4.8, 4.8 * h / w + 0.5), dpi=80)
    ax.set_xlim(x0, x0 + w)
    ax.set_ylim(y0 + h, y0)  # the view's y points down, as in the report's SVG
    ax.set_aspect("equal")
    ax.axis("off")
    ref = np.asarray(data["ref"])
    ax.plot(ref[:, 0], ref[:, 1], color="#999", lw=1)
    lines = {}
    for law, arm in data["arms"].items():
        st = data["styles"][law]
        color = st["color"]
        trail, = ax.plot([], [], color=color, lw=0.8, alpha=0.6)
        body, = ax.plot([], [], color=color, lw=2.6 * st["width"], alpha=st["opacity"],
                        ls=(0, tuple(st["dash"])) if st["dash"] else "-", marker="o",
                        ms=2 + 1.5 * st["width"], label=law)
        lines[law] = (np.asarray(arm), trail, body)
    ax.legend(loc="lower center", ncol=len(lines), frameon=False, fontsize=8,
              bbox_to_anchor=(0.5, -0.08))
    label = ax.set_title("", fontsize=9)

    def draw(k: int):
        for arm, trail, body in lines.values():
            body.set_data(arm[k, :, 0], arm[k, :, 1])
            tool = arm[max(0, k - trail_n):k + 1, -1]
            trail.set_data(tool[:, 0], tool[:, 1])
        label.set_text(f"paper case, {pset} gains — t = {t[k]:.2f} s")
        return [label, *(x for _a, *rest in lines.values() for x in rest)]

    movie = FuncAnimation(fig, draw, frames=[int(k) for k in ks], blit=False)
    with tempfile.TemporaryDirectory() as tmp:
        gif = Path(tmp) / "clip.gif"
        movie.save(gif, writer=PillowWriter(fps=fps))
        plt.close(fig)
        return atomic_write_bytes(out_gif, gif.read_bytes())


def clip_step(mcaps: dict[str, str], out: str, log: str, clip_s: float | None = CLIP_S
              ) -> None:
    """The workflow's step: mcaps '<law>/paper' -> recording; clip_s: the config's
    `figures: {clip_s: S}` (None: the whole run)."""
    from filerules import append_log

    runs = {k.split("/")[0]: p for k, p in mcaps.items()}
    path = paper_clip(runs, out, clip_s=clip_s)
    span = "the whole run" if clip_s is None else f"0-{clip_s:g} s"
    append_log(log, f"clip of {sorted(runs)} ({span}): {path} ({path.stat().st_size} bytes)")
