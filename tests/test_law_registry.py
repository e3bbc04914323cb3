"""Every place that lists the laws by name reads the one registry (issue 24, item 3).

A toy law registered in a fresh interpreter, before anything else is imported, must appear in
the command line's choices (fxsmc run, fxsmc fmu build, fxsmc system build), the workflow
schema's enum as the workflow validates a config with it, and the report's styles; a name
that is not registered stays refused by the same schema.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

PROBE = r'''
import contextlib, io, json, sys
from dataclasses import dataclass
from typing import ClassVar

from controllers import params as P


@dataclass(frozen=True)
class ToyParams(P.CTCParams):
    law: ClassVar[str] = "ToyPD"


P.register_law(ToyParams)

from fxsmc.cli import main  # noqa: E402  (imported after the registration, as a plug-in is)

helps = {}
for argv in (["run", "--help"], ["fmu", "build", "--help"], ["system", "build", "--help"]):
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.suppress(SystemExit):
        main(argv)
    helps[" ".join(argv[:-1])] = out.getvalue()

from cosim.sweep import load_schema, schema_problems  # noqa: E402

schema = sys.argv[1]
config = {"results": "r", "defaults": {}, "gains": {"ToyPD": {"Kp": 4.0}},
          "studies": {"a": {"laws": ["ToyPD", "CTC"], "params": ["paper"], "ics": ["paper"],
                            "scales": [0.2]}}}
bad = json.loads(json.dumps(config))
bad["studies"]["a"]["laws"] = ["NotALaw"]
bad["gains"] = {"NotALaw": {}}

from reports import figures as F  # noqa: E402

print(json.dumps({
    "helps": helps,
    "enum": load_schema(schema)["$defs"]["law"]["enum"],
    "problems": schema_problems(config, schema),
    "bad": schema_problems(bad, schema),
    "style": {k: [str(m["ToyPD"]) for m in (F.COLORS, F.LINESTYLES, F.MARKERS)]
              for k in ("ToyPD",)},
    "known": [str(F.COLORS[k]) for k in P.LAWS if k != "ToyPD"] + [F.COLORS["ref"]],
    "known_markers": [F.MARKERS[k] for k in P.LAWS if k != "ToyPD"],
    "get": F.style("ToyPD")["color"],
    "draw": list(F.DRAW_ORDER),
}))
'''


def _probe() -> dict:
    r = subprocess.run([sys.executable, "-c", PROBE, str(REPO / "workflows/config.schema.yaml")],
                       capture_output=True, text=True, cwd=REPO, timeout=300)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.splitlines()[-1])


def test_a_registered_law_appears_everywhere_the_laws_are_listed():
    got = _probe()
    for command, text in got["helps"].items():
        assert "ToyPD" in text, command
        assert "CTC" in text, command
    assert got["enum"][-1] == "ToyPD" and "CTC" in got["enum"]
    assert got["problems"] == []  # the workflow accepts the new law in a study and in gains
    assert any("NotALaw" in p and "studies.a.laws" in p for p in got["bad"]), got["bad"]
    assert any("NotALaw" in p and "gains" in p for p in got["bad"]), got["bad"]
    color, _ls, marker = got["style"]["ToyPD"]
    assert color.startswith("#") and color not in got["known"]
    assert marker not in got["known_markers"]
    assert got["get"] == color  # style() and .get() derive it too, not a black fallback
    assert "ToyPD" in got["draw"] and got["draw"][-1] == "FxNTSMC"


def test_the_schema_file_names_no_law():
    # the enum is set from the registry when the schema is loaded, never written by hand
    text = (REPO / "workflows/config.schema.yaml").read_text()
    for law in ("FxNTSMC", "NFTSMC1", "NFTSMC2", "CTC"):
        assert law not in text, law


# The same law registered at run time after every module that lists the laws is imported
# (a user's script that imports fxsmc first): each reads the registry when used, not a copy
# made at import.
LATE = r'''
import contextlib, io, json, sys
from dataclasses import dataclass
from typing import ClassVar

import pandas as pd

import cosim.config_schema, cosim.scenario, fmus.cli, fxsmc.cli, fxsmc.monte_carlo_cli
import fxsmc.system_cli, reports.animation, reports.monte_carlo_figures, reports.report
from controllers import params as P
from reports import figures as F, sweep_figures as S, tables as T


@dataclass(frozen=True)
class ToyParams(P.CTCParams):
    law: ClassVar[str] = "ToyPD"


P.register_law(ToyParams)

helps = {}
for argv in (["run", "--help"], ["fmu", "build", "--help"], ["system", "build", "--help"],
             ["monte-carlo", "--help"]):
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.suppress(SystemExit):
        fxsmc.cli.main(argv)
    helps[" ".join(argv[:-1])] = out.getvalue()
try:
    cosim.scenario.Scenario(law="ToyPD")
    scenario = "accepted"
except cosim.scenario.ScenarioError as exc:
    scenario = str(exc)
rows = pd.DataFrame({"law": ["ToyPD", "FxNTSMC"], "scale": [0.2, 0.2],
                     "status": ["completed"] * 2, "studies": ["uncertainty"] * 2,
                     **{c: [0.1, 0.2] for c in ("rmse_ex", "rmse_ey", "rmse_ez", "rmse_e1",
                                                "rmse_e2", "rmse_e3")}})
S.rmse_vs_scale(rows, sys.argv[1] + "/rmse")
print(json.dumps({
    "helps": helps,
    "scenario": scenario,
    "enum": cosim.config_schema.load_schema(sys.argv[2])["$defs"]["law"]["enum"],
    "color": F.style("ToyPD")["color"],
    "draw": list(F.DRAW_ORDER),
    "order": sorted(T.LAW_ORDER, key=T.LAW_ORDER.get),
    "svg": open(sys.argv[1] + "/rmse.svg").read().count("ToyPD"),
}))
'''


def test_a_law_registered_after_the_imports_appears_everywhere(tmp_path):
    r = subprocess.run([sys.executable, "-c", LATE, str(tmp_path),
                        str(REPO / "workflows/config.schema.yaml")],
                       capture_output=True, text=True, cwd=REPO, timeout=300)
    assert r.returncode == 0, r.stderr
    got = json.loads(r.stdout.splitlines()[-1])
    for command, text in got["helps"].items():
        assert "ToyPD" in text, command
    assert got["scenario"] == "accepted"
    assert got["enum"][-1] == "ToyPD"
    assert got["color"] != "k" and "ToyPD" in got["draw"] and got["draw"][-1] == "FxNTSMC"
    assert got["order"] == ["NFTSMC1", "NFTSMC2", "FxNTSMC", "CTC", "ToyPD"]
    assert got["svg"] >= 1  # the sweep figure draws it (its legend)


def test_the_papers_laws_are_one_list_and_table4_is_of_them():
    """controllers.params.PAPER_LAWS names the paper's laws; the paper's Table 4 has values
    for exactly these, and every module that means "the paper's laws" uses it."""
    from controllers.params import PAPER_LAWS
    from reports.paper_values import TABLE4

    assert set(TABLE4) == set(PAPER_LAWS)
    for path in sorted((REPO / "reports").glob("*.py")) + sorted((REPO / "cosim").glob("*.py")):
        text = path.read_text()
        for spelled in ('("FxNTSMC", "NFTSMC1", "NFTSMC2")', '("NFTSMC1", "NFTSMC2", "FxNTSMC")'):
            assert spelled not in text, (path.name, spelled)


def test_no_module_copies_the_laws_at_import():
    """A module-level `from controllers... import LAWS` would freeze the list at import and
    miss a law registered later; inside a function it reads the registry when called."""
    import ast

    found = []
    for pkg in ("filerules", "plant", "controllers", "fmus", "cosim", "reports", "fxsmc"):
        for path in sorted((REPO / pkg).rglob("*.py")):
            for node in ast.parse(path.read_text()).body:
                if isinstance(node, ast.ImportFrom) and any(a.name == "LAWS"
                                                            for a in node.names):
                    found.append(str(path.relative_to(REPO)))
    assert found == []


def test_a_law_name_must_be_a_word_of_letters_and_digits():
    """A law's name names files (results/fmus/<Law>.fmu), the FMU's model identifier and
    the workflow's wildcards (letters and digits): anything else is refused when the law is
    registered, in one line naming it."""
    import dataclasses

    import pytest

    from controllers import params as P

    before = dict(P.PARAM_CLASSES)
    try:
        for bad in ("Toy_PD", "toy-pd", "9PD", "", "PD law"):
            cls = dataclasses.make_dataclass("Bad", [], bases=(P.CTCParams,), frozen=True)
            cls.law = bad
            with pytest.raises(P.ParameterError, match="law name") as info:
                P.register_law(cls)
            assert repr(bad) in str(info.value) and "\n" not in str(info.value)
            assert P.PARAM_CLASSES == before
    finally:  # this process's registry as it was, whatever happened
        P.PARAM_CLASSES.clear()
        P.PARAM_CLASSES.update(before)
        P.LAWS = tuple(before)
