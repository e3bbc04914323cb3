"""The report with its Monte Carlo section in headless Chromium (the harness of
tests/test_report_browser.py): the section's figures load, nothing is logged as an error,
its contents link lands on it, and its tables do not widen the page."""

from __future__ import annotations

import pytest

from tests.test_monte_carlo_report import MC_CONFIG, _render
from tests.test_report_browser import _open, browser  # noqa: F401  (the fixture)


@pytest.fixture(scope="module")
def mc_page(browser, tmp_path_factory):  # noqa: F811
    root = tmp_path_factory.mktemp("mc_browser")
    _render(root, MC_CONFIG, {"special": {("NFTSMC1", 3): {"status": "diverged"},
                                          ("NFTSMC2", 5): {"never": (2,)}}})
    p = _open(browser, root / "results/report/report.html")
    yield p
    p.ws.close()


def test_the_sections_figures_load_without_errors(mc_page):
    imgs = mc_page.js("[...document.querySelectorAll('#monte-carlo ~ figure[id^=mc-] img')]"
                      ".map(i => [i.alt, i.complete, i.naturalWidth])")
    assert len(imgs) == 3 and all(ok and w > 0 for _, ok, w in imgs), imgs
    assert mc_page.errors() == []


def test_its_link_lands_on_it_and_the_page_does_not_overflow(mc_page):
    top = mc_page.js("""(() => { document.querySelector('nav.toc a[href="#monte-carlo"]').click();
        return document.getElementById('monte-carlo').getBoundingClientRect().top; })()""")
    assert abs(top) < 2, top
    width = mc_page.js("[document.documentElement.scrollWidth, innerWidth]")
    assert width[0] <= width[1], width
