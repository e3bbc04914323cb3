"""What a figure of the HTML report says: the `<figure id=...>` block of the page, the
image it embeds (checked to be the PNG the workflow wrote beside its SVG) and the text of
that SVG (written with svg.fonttype 'none', so its words are <text> elements)."""

from __future__ import annotations

import base64
import re
from pathlib import Path
from xml.etree import ElementTree


def figure_block(html: str, fig_id: str) -> str:
    """The report's `<figure id="fig_id">` ... `</figure>` block."""
    i = html.index(f'<figure id="{fig_id}">')
    return html[i:html.index("</figure>", i)]


def svg_text(svg: Path) -> str:
    """The words of an SVG's <text> elements, whitespace collapsed."""
    root = ElementTree.parse(svg).getroot()
    words = ["".join(t.itertext()) for t in root.iter("{http://www.w3.org/2000/svg}text")]
    return re.sub(r"\s+", " ", " ".join(words)).strip()


def shown_figure_text(html: str, figures_dir: Path, stem: str) -> str:
    """The text of the figure `stem` as the report shows it: its block's image must be
    figures_dir/<stem>.png, and the words are those of <stem>.svg beside it."""
    block = figure_block(html, stem.replace("_", "-"))
    m = re.search(r'<img src="data:image/png;base64,([^"]+)"', block)
    assert m, block[:300]
    assert base64.b64decode(m.group(1)) == (figures_dir / f"{stem}.png").read_bytes(), stem
    return svg_text(figures_dir / f"{stem}.svg")
