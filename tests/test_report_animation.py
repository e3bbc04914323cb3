"""The report's animation of the arms: data from the recordings' /tf frames, self-contained,
small, absent for recordings without frames; in a real headless Chromium it renders, moves
when played and logs no error; with JavaScript off the still frames show.

Recordings: short real runs of the three laws (paper gains); the equal-gain set is written
as recordings were before the robot channels (no /tf), so its section must say "absent".
"""

from __future__ import annotations

import base64
import json
import re

import numpy as np
import pytest

from cosim.loop import simulate, write_run
from cosim.recording.robot import read_frames
from cosim.scenario import Scenario
from reports.animation import RATE_HZ, arm_animation
from reports.figures import COLORS
from reports.pipeline import _animations
from reports.report import build_report
from tests.test_report import write_sweep
from tests.test_report_browser import _open, browser  # noqa: F401 (the fixture)
from tests.test_robot_frames import HOST, _old_style

LAWS = ("FxNTSMC", "NFTSMC1", "NFTSMC2")


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("anim")
    mcaps = {}
    for law in LAWS:
        for pset in ("paper", "equal-gain"):
            result = simulate(Scenario(law=law, params=pset, duration_s=1.0, via="python"),
                              progress=False)
            path = tmp / law / pset / "run.mcap"
            path.parent.mkdir(parents=True)
            if pset == "paper":
                write_run(result, path, host=HOST)
            else:
                _old_style(result, path, "json")
            mcaps[f"{law}/{pset}"] = str(path)
    sweep = write_sweep(tmp)
    out = tmp / "results/report/report.html"
    anims = _animations(mcaps)
    build_report(table_csv=sweep["csv"], figures_dir=sweep["figures"],
                 provenance={"git_commit": "abc", "versions": {}, "host": "h"},
                 delta_rms={}, config={"results": "results", "studies": {}}, out_html=out,
                 animations=anims)
    return out, mcaps, anims


def test_animation_data_are_the_recorded_frames(report):
    _out, mcaps, anims = report
    assert anims["equal-gain"] is None  # recordings without /tf
    data = json.loads(anims["paper"]["json"])
    assert set(data["arms"]) == set(LAWS)
    assert data["colors"] == {law: COLORS[law] for law in LAWS}
    frames = read_frames(mcaps["FxNTSMC/paper"])
    stride = round(RATE_HZ and (1 / RATE_HZ) / float(np.diff(frames.t).mean()))
    assert len(data["t"]) == len(frames.t[::stride])
    assert abs(np.diff(data["t"]).mean() - 1 / RATE_HZ) < 1e-9
    arm = np.array(data["arms"]["FxNTSMC"])  # (K, links, 2)
    assert arm.shape == (len(data["t"]), len(frames.names), 2)
    # the tool's drawn point moves as the recorded tool point does: the projection is a
    # fixed linear map, so the drawn path's extent scales with the recorded one
    moved = np.linalg.norm(np.diff(arm[:, -1], axis=0), axis=1).sum()
    assert moved > 0.01
    # the laws' arms differ (each from its own recording), the base does not move
    assert not np.array_equal(arm, np.array(data["arms"]["NFTSMC1"]))
    assert np.ptp(arm[:, 0], axis=0).max() == 0


def test_report_section_is_self_contained_and_small(report):
    out, _mcaps, _anims = report
    html = out.read_text(encoding="utf-8")
    section = html[html.index('id="animation"'):html.index('id="failed"')]
    assert section.count('<figure class="anim"') == 1
    assert 'class="anim-play"' in section and 'type="range"' in section
    assert '<script type="application/json" class="anim-data">' in section
    assert section.count("<noscript>") == 1 and section.count('class="still"') >= 2
    absent = section[section.index('id="anim-equal-gain"'):]
    assert "absent" in absent[:400]
    # nothing loaded from elsewhere: no external script, image, style or fetch
    assert not re.search(r"<script[^>]+src=|<link[^>]+href=|https?://(?!www\.w3\.org/2000/svg)",
                         section)
    assert len(section.encode()) < 400_000, len(section.encode())


def test_older_recordings_only_the_sections_say_absent(tmp_path):
    sweep = write_sweep(tmp_path)
    out = tmp_path / "r.html"
    build_report(table_csv=sweep["csv"], figures_dir=sweep["figures"],
                 provenance={"git_commit": "abc", "versions": {}, "host": "h"},
                 delta_rms={}, config={"results": "results", "studies": {}}, out_html=out)
    html = out.read_text(encoding="utf-8")
    section = html[html.index('id="animation"'):html.index('id="failed"')]
    assert section.count("absent —") == 2 and '<figure class="anim"' not in section
    assert arm_animation({}, "paper") is None


def _shot(page, selector: str) -> bytes:
    rect = page.js(f"""(() => {{ const el = document.querySelector({json.dumps(selector)});
        el.scrollIntoView(); const r = el.getBoundingClientRect();
        return [r.x + scrollX, r.y + scrollY, r.width, r.height]; }})()""")
    x, y, w, h = rect
    assert w > 100 and h > 50, rect
    # clip is in page coordinates
    shot = page.call("Page.captureScreenshot", format="png",
                     clip={"x": x, "y": y, "width": w, "height": h, "scale": 1})
    return base64.b64decode(shot["data"])


def test_animation_renders_and_moves_in_a_browser(browser, report):  # noqa: F811
    out, _mcaps, _anims = report
    page = _open(browser, out)
    try:
        fig = "#anim-paper"
        n_lines = page.js(f"document.querySelectorAll('{fig} svg.anim-view polyline').length")
        assert n_lines == 1 + 2 * len(LAWS)  # reference, and per law its trail and arm
        before = _shot(page, f"{fig} svg.anim-view")
        assert page.js(f"document.querySelector('{fig} .anim-slider').value") == "0"
        page.js(f"document.querySelector('{fig} .anim-play').click()")
        page.js("new Promise(r => setTimeout(r, 700))")
        value = int(page.js(f"document.querySelector('{fig} .anim-slider').value"))
        assert value > 0
        after = _shot(page, f"{fig} svg.anim-view")
        assert before != after
        assert page.js(f"document.querySelector('{fig} .anim-time').textContent") != "t = 0.00 s"
        # the slider moves the arms too
        page.js(f"""(() => {{ const s = document.querySelector('{fig} .anim-slider');
            s.value = 3; s.dispatchEvent(new Event('input')); }})()""")
        assert page.js(f"document.querySelector('{fig} .anim-time').textContent") == "t = 0.12 s"
        assert page.errors() == []
    finally:
        page.ws.close()


def test_without_javascript_the_still_frames_show(browser, report):  # noqa: F811
    import urllib.request

    from tests.test_report_browser import Page

    out, _mcaps, _anims = report
    port = re.search(r":(\d+)/", browser).group(1)
    req = urllib.request.Request(f"http://127.0.0.1:{port}/json/new?about:blank", method="PUT")
    with urllib.request.urlopen(req, timeout=30) as r:
        page = Page(json.loads(r.read())["webSocketDebuggerUrl"])
    try:
        page.call("Page.enable")
        page.call("Emulation.setScriptExecutionDisabled", value=True)
        page.call("Page.navigate", url=out.as_uri())
        page.wait_for("Page.loadEventFired")
        page.call("Emulation.setScriptExecutionDisabled", value=False)  # to measure only
        sizes = page.js("""[...document.querySelectorAll('#anim-paper .stills svg')]
            .map(s => s.getBoundingClientRect().width)""")
        # with scripting off at load, the noscript strip was parsed as content
        assert sizes and min(sizes) > 50, sizes
    finally:
        page.ws.close()


def test_each_arm_stays_visible_where_the_laws_coincide(report):
    """NFTSMC1 and NFTSMC2 follow nearly the same path: NFTSMC1 is drawn first, wide and
    translucent, NFTSMC2 dashed on top; the page's data, its still frames and the caption's
    legend carry those styles."""
    out, _mcaps, anims = report
    data = json.loads(anims["paper"]["json"])
    st = data["styles"]
    assert list(data["arms"])[:2] == ["NFTSMC1", "NFTSMC2"]  # the order they are drawn in
    assert st["NFTSMC1"]["width"] > 1.5 * st["NFTSMC2"]["width"]
    assert st["NFTSMC1"]["opacity"] < 0.7 and st["NFTSMC2"]["dash"] and not st["NFTSMC1"]["dash"]
    strip = anims["paper"]["svg_strip"]
    assert "stroke-dasharray" in strip
    html = out.read_text(encoding="utf-8")
    assert "NFTSMC2 dashed on top of it" in html
