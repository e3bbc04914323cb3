"""The report opened in a real headless Chromium, driven over the DevTools protocol: every
image loads, nothing is logged as an error, every table-of-contents link lands on its
section, and the "All runs" table keeps its header in view while it scrolls.

Needs /usr/bin/chromium (Debian's `chromium`, installed by .ci/setup); skips, saying so,
only when it is absent. The report is the one tests/test_report.py renders from a small
synthetic sweep with a diverged run, with real PNG figures.
"""

from __future__ import annotations

import itertools
import json
import re
import shutil
import subprocess
import time
from pathlib import Path

import pytest

from tests.test_report import render

# Debian's chromium (.ci/setup installs it); else a Chromium or Chrome already there (GitHub's
# Ubuntu runners have google-chrome, and Ubuntu's chromium package is a snap)
CHROMIUM = next((shutil.which(b) for b in ("chromium", "chromium-browser", "google-chrome")
                 if shutil.which(b)),
                "/usr/bin/chromium" if Path("/usr/bin/chromium").is_file() else None)
FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync")


class Page:
    """One tab, over the DevTools websocket; events are kept for `errors`."""

    def __init__(self, ws_url: str):
        import websocket

        # Chromium refuses a websocket with an Origin it was not told to allow
        self.ws = websocket.create_connection(ws_url, timeout=30, suppress_origin=True)
        self.ids = itertools.count(1)
        self.events: list[dict] = []

    def call(self, method: str, **params):
        i = next(self.ids)
        self.ws.send(json.dumps({"id": i, "method": method, "params": params}))
        while True:
            msg = json.loads(self.ws.recv())
            if msg.get("id") == i:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return msg.get("result", {})
            self.events.append(msg)

    def wait_for(self, method: str, timeout: float = 30.0) -> dict:
        end = time.monotonic() + timeout
        for msg in self.events:
            if msg.get("method") == method:
                return msg
        while time.monotonic() < end:
            msg = json.loads(self.ws.recv())
            self.events.append(msg)
            if msg.get("method") == method:
                return msg
        raise TimeoutError(method)

    def js(self, expression: str):
        r = self.call("Runtime.evaluate", expression=expression, returnByValue=True,
                      awaitPromise=True)
        if "exceptionDetails" in r:
            raise RuntimeError(r["exceptionDetails"])
        return r["result"].get("value")

    def errors(self, events: list[dict] | None = None) -> list[str]:
        out = []
        for m in self.events if events is None else events:
            p = m.get("params", {})
            if m.get("method") == "Runtime.exceptionThrown":
                out.append(json.dumps(p.get("exceptionDetails", {}))[:300])
            elif m.get("method") == "Runtime.consoleAPICalled" and p.get("type") in (
                    "error", "assert"):
                out.append(json.dumps(p.get("args", []))[:300])
            elif m.get("method") == "Log.entryAdded" and p["entry"]["level"] == "error":
                out.append(p["entry"].get("text", "")[:300])
        return out


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    if CHROMIUM is None:
        pytest.skip("chromium is not installed (apt-get install chromium; .ci/setup does)")
    profile = tmp_path_factory.mktemp("chromium-profile")
    proc = subprocess.Popen([CHROMIUM, *FLAGS, f"--user-data-dir={profile}",
                             "--remote-debugging-port=0", "--window-size=1280,900",
                             "about:blank"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        url = None
        end = time.monotonic() + 60
        while url is None and time.monotonic() < end:
            line = proc.stderr.readline()
            if not line and proc.poll() is not None:
                break
            m = re.search(r"DevTools listening on (ws://\S+)", line)
            url = m.group(1) if m else None
        assert url, f"chromium did not start (exit {proc.poll()})"
        yield url
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def _open(browser_ws: str, file: Path) -> Page:
    import urllib.request

    port = re.search(r":(\d+)/", browser_ws).group(1)
    req = urllib.request.Request(f"http://127.0.0.1:{port}/json/new?about:blank", method="PUT")
    with urllib.request.urlopen(req, timeout=30) as r:
        target = json.loads(r.read())
    page = Page(target["webSocketDebuggerUrl"])
    for domain in ("Page", "Runtime", "Log"):
        page.call(f"{domain}.enable")
    page.call("Page.navigate", url=file.as_uri())
    page.wait_for("Page.loadEventFired")
    return page


@pytest.fixture(scope="module")
def page(browser, tmp_path_factory):
    html = tmp_path_factory.mktemp("browser_report")
    render(html)
    p = _open(browser, html / "results/report/report.html")
    yield p
    p.ws.close()


def test_every_image_loads(page):
    imgs = page.js("[...document.images].map(i => [i.alt, i.complete, i.naturalWidth])")
    # the paper case's six runs: Figures 3-8 and 5-8 of the equal-gain set (10); the three
    # sweep studies did not run, so their figures are 'Not run' notes, not images
    assert len(imgs) >= 10
    assert [i for i in imgs if not (i[1] and i[2] > 0)] == []


def test_no_console_errors(page):
    # a deliberate error shows that errors are seen at all (then it is dropped)
    n = len(page.events)
    page.js("console.error('probe')")
    page.call("Runtime.evaluate", expression="1")
    assert any("probe" in e for e in page.errors(page.events[n:]))
    del page.events[n:]
    assert page.errors() == []


def test_contents_links_land_on_their_sections(page):
    hrefs = page.js("[...document.querySelectorAll('nav.toc a')].map(a => a.hash.slice(1))")
    assert len(hrefs) >= 8
    for target in hrefs:
        top = page.js(f"""(() => {{
            const el = document.getElementById({json.dumps(target)});
            if (!el) return null;
            document.querySelector('nav.toc a[href="#{target}"]').click();
            return el.getBoundingClientRect().top; }})()""")
        assert top is not None, f"#{target} has no element"
        # the clicked section is scrolled to the top of the window (the last ones may sit
        # lower when the page ends before they reach the top)
        at_end = page.js("window.scrollY + innerHeight >= document.body.scrollHeight - 2")
        assert abs(top) < 2 or at_end, (target, top)


def test_all_runs_header_stays_in_view_and_the_page_does_not_overflow(page):
    # a sweep of a few hundred runs: the six rows repeated, then the box scrolled down and right
    box = page.js("""(() => { const b = document.querySelector('.runs');
        const body = b.querySelector('tbody'), rows = [...body.rows];
        for (let k = 0; k < 50; k++) rows.forEach(r => body.appendChild(r.cloneNode(true)));
        document.getElementById('all-runs').scrollIntoView();
        if (b.scrollHeight <= b.clientHeight + 100) return 'the box does not scroll';
        b.scrollTop = 2000; b.scrollLeft = b.scrollWidth;
        const top = b.getBoundingClientRect().top;
        const th = b.querySelector('thead th').getBoundingClientRect().top;
        const key = b.querySelector('tbody .key').getBoundingClientRect().left;
        return [top, th, key, b.getBoundingClientRect().left]; })()""")
    top, th, key, left = box
    assert abs(th - top) < 2 and abs(key - left) < 2, box  # header and run column pinned
    width = page.js("[document.documentElement.scrollWidth, innerWidth]")
    assert width[0] <= width[1], width  # no column pushed past the page's edge
