"""A short clip of the paper case for slides and the README: the laws' arms, overlaid,
along the reference, as an animated GIF (Pillow, which matplotlib already depends on).

The frames are those of the report's animation (`reports.animation.arm_animation`: the
recordings' /tf link frames, the same oblique view, the same line styles: NFTSMC1 wide and
translucent under NFTSMC2's dashes, since the two nearly coincide); the clip shows the whole
run by default (`clip_s`: its first seconds only, e.g. the transient) at `FPS` frames per
second, in real time.

How it is drawn: what stays (the reference, the legend) is rendered once; each frame
redraws only what moves (the arms, their trails, the time in the title) onto a copy of that
background, in the order a whole draw of the figure would use: the same pixels as
matplotlib's own animation writer (`FuncAnimation` + `PillowWriter`), which drew every frame
twice in full, legend and text layout included (tests/test_clip.py compares the GIFs byte
for byte). The GIF encoding is Pillow's as before (each frame its own adaptive palette).
"""

from __future__ import annotations

import io
import json
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Final

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from filerules import atomic_write_bytes  # noqa: E402
from reports.animation import arm_animation  # noqa: E402

CLIP_S: Final = None  # the whole run; a number: its first CLIP_S seconds
FPS: Final = 12.5  # 25 Hz frames, every second one: real time
TRAIL_S: Final = 2.0


def clip_figure(data: dict, pset: str = "paper", clip_s: float | None = CLIP_S,
                fps: float = FPS):
    """The clip's figure from `arm_animation`'s data (its "json", parsed).

    Returns (fig, frames, update, moving, over): the frame indices into data["t"] (one per
    1/fps s up to clip_s), update(k) that sets the moving artists to frame k, the moving
    artists in the order a whole draw draws them, and the static artists drawn above them
    (the legend)."""
    t = np.asarray(data["t"])
    step = float(np.diff(t).mean()) if t.size > 1 else 1.0
    every = max(1, int(round(1.0 / (fps * step))))
    end = float(t[-1]) if clip_s is None else float(clip_s)
    ks = [int(k) for k in np.flatnonzero(t <= end + 1e-9)[::every]]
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
    legend = ax.legend(loc="lower center", ncol=len(lines), frameon=False, fontsize=8,
                       bbox_to_anchor=(0.5, -0.08))
    label = ax.set_title("", fontsize=9)

    def update(k: int) -> None:
        for arm, trail, body in lines.values():
            body.set_data(arm[k, :, 0], arm[k, :, 1])
            tool = arm[max(0, k - trail_n):k + 1, -1]
            trail.set_data(tool[:, 0], tool[:, 1])
        label.set_text(f"paper case, {pset} gains — t = {t[k]:.2f} s")

    # a whole draw: the lines (zorder 2, in the order added), the title (3), the legend (5)
    moving = [x for _arm, *rest in lines.values() for x in rest] + [label]
    return fig, ks, update, moving, [legend]


def render_frames(fig, frames: Sequence[int], update: Callable[[int], None],
                  moving: Sequence, over: Sequence = (), dpi: float | None = None
                  ) -> Iterator[np.ndarray]:
    """Each frame as the (H, W, 4) uint8 RGBA pixels of a whole draw of `fig` at `dpi`
    (None: savefig's, as matplotlib's animation writers use), drawing only `moving` per
    frame onto the rest rendered once. `over`: every static artist a whole draw draws above
    the moving ones (the clip's legend; its axes are off: no spines or ticks); one that
    overlaps the axes the moving ones are clipped to is redrawn per frame too, so that the
    order, hence every pixel, stays that of a whole draw."""
    if dpi is None:
        dpi = plt.rcParams["savefig.dpi"]
        dpi = fig.dpi if dpi == "figure" else dpi
    fig.set_dpi(dpi)
    canvas = fig.canvas
    update(frames[0])  # the title's place is set by a draw with text in it
    canvas.draw()
    areas = [a.axes.bbox for a in moving if a.axes is not None]
    per_frame = list(moving) + [a for a in over if any(
        a.get_window_extent(canvas.get_renderer()).padded(1).overlaps(b) for b in areas)]
    for a in per_frame:
        a.set_animated(True)
    canvas.draw()  # everything else, once
    background = canvas.copy_from_bbox(fig.bbox)
    renderer = canvas.get_renderer()
    for k in frames:
        update(k)
        canvas.restore_region(background)
        for a in per_frame:
            a.draw(renderer)
        yield np.asarray(canvas.buffer_rgba()).copy()


def gif_bytes(frames: Iterator[np.ndarray], fps: float = FPS) -> bytes:
    """The GIF of RGBA frames as matplotlib's PillowWriter writes it (opaque frames as RGB,
    each converted to its own adaptive palette, as Pillow's GIF writer would: converted as
    they come, so that only the palette images are held)."""
    from PIL import Image

    images = []
    for rgba in frames:
        im = Image.fromarray(rgba, "RGBA")
        if im.getextrema()[3][0] == 255:
            im = im.convert("RGB").convert("P", palette=Image.Palette.ADAPTIVE)
        images.append(im)
    buf = io.BytesIO()
    images[0].save(buf, format="GIF", save_all=True, append_images=images[1:],
                   duration=int(1000 / fps), loop=0)
    return buf.getvalue()


def paper_clip(mcaps: Mapping[str, str | Path], out_gif: str | Path, pset: str = "paper",
               clip_s: float | None = CLIP_S, fps: float = FPS) -> Path:
    """Write the clip of ``mcaps`` (law -> recording) to ``out_gif``, atomically.

    Raises ValueError when no recording has link frames (nothing to show)."""
    anim = arm_animation(mcaps, pset)
    if anim is None:
        raise ValueError(f"no recording of {sorted(mcaps)} has link frames (/tf): no clip")
    fig, ks, update, moving, over = clip_figure(json.loads(anim["json"]), pset, clip_s, fps)
    try:
        data = gif_bytes(render_frames(fig, ks, update, moving, over), fps)
    finally:
        plt.close(fig)
    return atomic_write_bytes(out_gif, data)


def clip_step(mcaps: dict[str, str], out: str, log: str, clip_s: float | None = CLIP_S
              ) -> None:
    """The workflow's step: mcaps '<law>/paper' -> recording; clip_s: the config's
    `figures: {clip_s: S}` (None: the whole run)."""
    from filerules import append_log

    runs = {k.split("/")[0]: p for k, p in mcaps.items()}
    path = paper_clip(runs, out, clip_s=clip_s)
    span = "the whole run" if clip_s is None else f"0-{clip_s:g} s"
    append_log(log, f"clip of {sorted(runs)} ({span}): {path} ({path.stat().st_size} bytes)")
