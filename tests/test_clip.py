"""The paper-case clip: an animated GIF whose frames move, made from the recordings' frames;
no frames -> a clear error and no file."""

from __future__ import annotations

import pytest
from PIL import Image, ImageChops

from cosim.loop import simulate, write_run
from cosim.scenario import Scenario
from reports.clip import paper_clip
from tests.test_robot_frames import HOST, _old_style


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("clip")
    new, old = {}, {}
    for law in ("FxNTSMC", "NFTSMC1"):
        result = simulate(Scenario(law=law, duration_s=0.6, via="python"), progress=False)
        new[law] = write_run(result, tmp / f"{law}.mcap", host=HOST)
        old[law] = _old_style(result, tmp / f"{law}_old.mcap", "json")
    return new, old


def test_clip_is_an_animated_gif_that_moves(runs, tmp_path):
    out = paper_clip(runs[0], tmp_path / "figures" / "paper_arm.gif")
    with Image.open(out) as im:
        assert im.format == "GIF" and im.n_frames >= 5
        im.seek(0)
        first = im.convert("RGB")
        im.seek(im.n_frames - 1)
        last = im.convert("RGB")
    assert ImageChops.difference(first, last).getbbox() is not None  # the arms moved
    assert out.stat().st_size < 2_000_000


def test_no_frames_no_clip(runs, tmp_path):
    with pytest.raises(ValueError, match="no recording .* has link frames"):
        paper_clip(runs[1], tmp_path / "x.gif")
    assert not (tmp_path / "x.gif").exists()


def test_clip_covers_the_whole_run_unless_told(runs, tmp_path):
    """By default the clip runs to the end of the recordings (0.6 s at FPS: 1 + 0.6 x FPS
    frames, one per 1/FPS s); clip_s = 0.3 stops it at 0.3 s."""
    from reports.clip import FPS

    with Image.open(paper_clip(runs[0], tmp_path / "whole.gif")) as im:
        whole = im.n_frames
    with Image.open(paper_clip(runs[0], tmp_path / "part.gif", clip_s=0.3)) as im:
        part = im.n_frames
    assert whole >= round(0.6 * FPS) and part < whole
    assert abs(whole / part - 2.0) < 0.5


def _reference_gif(data, path, fps):
    """The clip as matplotlib's own animation writer makes it from the same figure: every
    frame a whole draw (FuncAnimation, blit off) saved by PillowWriter."""
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation, PillowWriter

    from reports.clip import clip_figure

    fig, ks, update, _moving, _over = clip_figure(data, "paper", None, fps)
    movie = FuncAnimation(fig, lambda k: update(k), frames=ks, blit=False)
    movie.save(path, writer=PillowWriter(fps=fps))
    plt.close(fig)
    return path.read_bytes()


def test_clip_equals_matplotlibs_animation_writer_byte_for_byte(runs, tmp_path):
    """Drawing only what moves onto a background rendered once gives the GIF that
    FuncAnimation + PillowWriter give drawing each frame whole (which was the code)."""
    import json

    from reports.animation import arm_animation
    from reports.clip import FPS

    data = json.loads(arm_animation(runs[0], "paper")["json"])
    ours = paper_clip(runs[0], tmp_path / "ours.gif").read_bytes()
    assert ours == _reference_gif(data, tmp_path / "theirs.gif", FPS)


def _legend_on_data_figure():
    import matplotlib.pyplot as plt
    import numpy as np

    fig, ax = plt.subplots(figsize=(2, 2), dpi=50)
    ax.plot([0, 1], [0, 1], color="#999", label="static")
    moving, = ax.plot([], [], lw=6, alpha=0.6, label="moving")
    ax.axis("off")  # as the clip's: no spines or ticks above the lines
    legend = ax.legend(loc="center")  # on the data the moving line crosses
    title = ax.set_title("")
    xs = np.linspace(0, 1, 50)

    def update(k):
        moving.set_data(xs, (xs + 0.1 * k) % 1.0)
        title.set_text(f"k = {k}")

    return fig, update, [moving, title], [legend]


def _whole_draws(fig, update, artists, frames):
    import io

    import numpy as np

    for a in artists:
        a.set_animated(False)
    out = []
    for k in frames:
        update(k)
        buf = io.BytesIO()
        fig.savefig(buf, format="rgba", dpi=50)
        w, h = fig.canvas.get_width_height()
        out.append(np.frombuffer(buf.getvalue(), np.uint8).reshape(h, w, 4))
    return out


def test_frames_keep_a_whole_draws_order_where_the_legend_lies_on_the_data():
    """A legend over the moving lines is drawn above them in a whole draw: the frames then
    redraw it per frame and equal a whole draw's pixels (savefig, raw RGBA) each; left in
    the background instead (over=()), they would not (the check can fail)."""
    import matplotlib.pyplot as plt
    import numpy as np

    from reports.clip import render_frames

    frames = range(4)
    fig, update, moving, over = _legend_on_data_figure()
    got = list(render_frames(fig, frames, update, moving, over, dpi=50))
    want = _whole_draws(fig, update, moving + over, frames)
    plt.close(fig)
    assert all(np.array_equal(g, w) for g, w in zip(got, want, strict=True))
    fig, update, moving, over = _legend_on_data_figure()
    below = list(render_frames(fig, frames, update, moving, (), dpi=50))
    plt.close(fig)
    assert not all(np.array_equal(g, w) for g, w in zip(below, want, strict=True))
