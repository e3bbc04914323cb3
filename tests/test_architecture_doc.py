"""ARCHITECTURE.md matches the code: every path and every module or object it names exists,
the layer table lists exactly the packages tests/test_architecture.py enforces, and the
README links it and points at nothing outside the repository."""

from __future__ import annotations

import importlib
import re
from pathlib import Path

from tests.test_architecture import LAYERS

REPO = Path(__file__).resolve().parents[1]
DOC = (REPO / "ARCHITECTURE.md").read_text(encoding="utf-8")
CODE = re.findall(r"`([^`\s]+)`", DOC)
PATH_RE = re.compile(r"[\w.-]+(/[\w.-]*)+|[\w-]+\.(py|md|smk|yaml|c|j2)")
DOTTED_RE = re.compile(rf"({'|'.join(LAYERS)})(\.\w+)+")


def _paths() -> list[str]:
    return [c.rstrip(".,") for c in CODE if PATH_RE.fullmatch(c.rstrip(".,"))
            and not c.startswith("results/")]  # outputs, made by the workflow


def _resolve(dotted: str) -> object:
    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ModuleNotFoundError:
            continue
        for attr in parts[i:]:
            obj = getattr(obj, attr)
        return obj
    raise ModuleNotFoundError(dotted)


def test_the_doc_names_paths_and_modules_at_all():
    assert len(_paths()) > 40 and sum(bool(DOTTED_RE.fullmatch(c)) for c in CODE) > 15


def test_every_path_it_names_exists():
    missing = [p for p in _paths() if not (REPO / p).exists()]
    assert not missing, missing


def test_every_module_and_object_it_names_exists():
    from cosim.recording import HOST_RECORD, RUN_RECORD

    missing = []
    for c in CODE:
        if c in (RUN_RECORD, HOST_RECORD):  # metadata record names, not modules
            continue
        if DOTTED_RE.fullmatch(c):
            try:
                _resolve(c)
            except (ImportError, AttributeError):
                missing.append(c)
    assert not missing, missing


def test_the_layer_table_is_the_enforced_one():
    rows = re.findall(r"^\| (\d) \| `(\w+)/` \|", DOC, flags=re.M)
    assert {pkg: int(layer) for layer, pkg in rows} == LAYERS


def test_readme_links_the_architecture_and_stays_inside_the_repository():
    readme = (REPO / "README.md").read_text(encoding="utf-8")
    assert "(ARCHITECTURE.md)" in readme
    for text in (readme, DOC):
        assert "../" not in text and "/work/" not in text
