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
