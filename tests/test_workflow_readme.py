"""The README's commands run as written after `.ci/setup` (issue 12, items 9 and 10): the
tools live in .venv/bin, so every block that calls them bare activates the environment
first; nothing it links to lies outside the repository; it says where the smoke config's
results go."""

from __future__ import annotations

import re
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]
README = (REPO / "README.md").read_text(encoding="utf-8")
TOOLS = ("fxsmc", "snakemake", "python", "pytest")  # what .ci/setup puts in .venv/bin


def _bash_blocks(text: str) -> list[list[str]]:
    blocks = re.findall(r"```bash\n(.*?)```", text, flags=re.DOTALL)
    return [[line.split("#")[0].strip() for line in b.splitlines()] for b in blocks]


def test_every_bare_tool_call_comes_after_the_activation():
    calls = 0
    for block in _bash_blocks(README):
        active = False
        for line in filter(None, block):
            for cmd in (c.strip() for c in line.split("&&")):
                if cmd == "source .venv/bin/activate":
                    active = True
                elif cmd.split()[0] in TOOLS:
                    calls += 1
                    assert active, f"{cmd!r}: `source .venv/bin/activate` first, or .venv/bin/"
    assert calls >= 10  # the blocks were found


def test_the_readme_points_inside_the_repository():
    assert "../" not in README
    for target in re.findall(r"\]\(([^)#]+)", README):
        assert not re.match(r"\w+://", target), target
        assert (REPO / target).exists(), target


def test_the_readme_says_where_the_smoke_results_go():
    smoke = yaml.safe_load((REPO / "workflows/smoke.yaml").read_text())
    default = yaml.safe_load((REPO / "workflows/config.yaml").read_text())
    assert smoke["results"] != default["results"]
    assert f"{smoke['results']}/report/report.html" in README
    assert f"--configfile workflows/smoke.yaml   # two short runs -> {smoke['results']}/" in README


def test_the_cli_examples_write_under_the_ignored_results_folder():
    """issue 25, item 5: the README's `fxsmc` examples leave nothing in the repository's
    root: every file they write (--out, --json) is under results/, which git ignores."""
    import subprocess

    outs = []
    for block in _bash_blocks(README):
        for line in filter(None, block):
            for cmd in (c.strip() for c in line.split("&&")):
                words = cmd.split()
                if words[:1] != ["fxsmc"]:
                    continue
                outs += [words[i + 1] for i, w in enumerate(words[:-1]) if w in ("--out",
                                                                                   "--json")]
    assert len(outs) >= 8, outs
    bad = [o for o in outs if not o.startswith("results/")]
    assert not bad, bad
    ignored = subprocess.run(["git", "check-ignore", *outs], cwd=REPO, capture_output=True,
                             text=True).stdout.split()
    assert sorted(ignored) == sorted(outs)
