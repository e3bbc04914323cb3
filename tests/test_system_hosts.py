"""Every parameter of our .ssp reaches the FMUs in a host that reads only the binding types
OMSimulator reads (ssv:Real, ssv:Integer, ssv:Boolean; its Values.cpp,
importStartValuesHelper, logs "Unknown ParameterBinding-type" for any other and leaves the
FMU's start value).

The host here is written in this file and shares nothing with fmus.system: it parses the
SSD and the parameter sets with lxml, keeps what such a host keeps, sets each value on the
FMU variable of that name with fmpy (fmi2SetReal / fmi2SetInteger / fmi2SetBoolean by the
binding's type; an FMI 2.0 Enumeration takes fmi2SetInteger), and steps the components in
the SSD's connection order. A non-default branch (front-down, from another q0, with a
changed gain and scale) must then run the experiment of our master (`fxsmc run --plant
reference`) and of `fxsmc system run` (the ordered schedule, the default).
"""

from __future__ import annotations

import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest
from lxml import etree

from cosim.loop import simulate
from cosim.scenario import Scenario
from cosim.system_build import build_system
from cosim.system_run import run_system
from tests.test_system_loop import parts  # noqa: F401 - the fixture

NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues"}
HOST_TYPES = {"Real": float, "Integer": int, "Boolean": lambda s: s in ("true", "1")}
# the binding type -> the FMI 2.0 variable types it can be set on, with which setter
SETTERS = {"Real": ({"Real"}, "setReal"), "Integer": ({"Integer", "Enumeration"}, "setInteger"),
           "Boolean": ({"Boolean"}, "setBoolean")}
# the case: NFTSMC2 on the front-down branch from another q0, B and s changed
CASE = dict(law="NFTSMC2", params="paper", param_overrides={"B": 0.2}, uncertainty_scale=0.3,
            ic="custom", q0_rad=(-1.5, -0.9, -0.6), plant="reference", via="fmu",
            duration_s=0.3)


def _local(el) -> str:
    return etree.QName(el).localname


def host_bindings(ssp: Path) -> tuple[dict[str, dict[str, tuple[str, object]]], list[str]]:
    """({component: {variable: (binding type, value)}}, the host's errors): the component
    sets first, then the root's (which take precedence, SSP 1.0 5.3.x)."""
    with zipfile.ZipFile(ssp) as zf:
        root = etree.fromstring(zf.read("SystemStructure.ssd"))
        system = root.find("ssd:System", NS)
        sets = []
        for comp in system.iterfind("ssd:Elements/ssd:Component", NS):
            for ps in comp.iterfind("ssd:ParameterBindings/ssd:ParameterBinding/"
                                    "ssd:ParameterValues/ssv:ParameterSet", NS):
                sets.append((comp.get("name") + ".", ps))
        for b in system.iterfind("ssd:ParameterBindings/ssd:ParameterBinding", NS):
            sets.append(("", etree.fromstring(zf.read(b.get("source")))))
    values: dict[str, dict[str, tuple[str, object]]] = {}
    errors = []
    for prefix, ps in sets:
        for p in ps.iterfind("ssv:Parameters/ssv:Parameter", NS):
            typed = [c for c in p if _local(c) in HOST_TYPES]
            if not typed:
                errors.append(f"{prefix}{p.get('name')}: Unknown ParameterBinding-type "
                              f"({', '.join(_local(c) for c in p)})")
                continue
            kind = _local(typed[0])
            comp, var = (prefix + p.get("name")).split(".", 1)
            values.setdefault(comp, {})[var] = (kind, HOST_TYPES[kind](typed[0].get("value")))
    return values, errors


def host_run(ssp: Path, tmp: Path, steps: int, *,
             jacobi: bool = False) -> dict[str, np.ndarray]:
    """The components of `ssp` with the host's bindings, in the SSD's connection order:
    {"comp.var": (steps + 1,)} of every connected output, from t0 (after initialization).
    `jacobi`: after each step every output is read before any input is set (libcosim's
    fixed-step master: the torque one step late), still in order at initialization."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    values, errors = host_bindings(ssp)
    assert errors == []
    with zipfile.ZipFile(ssp) as zf:
        root = etree.fromstring(zf.read("SystemStructure.ssd"))
        system = root.find("ssd:System", NS)
        fmus, variables = {}, {}
        for comp in system.iterfind("ssd:Elements/ssd:Component", NS):
            name = comp.get("name")
            path = tmp / f"{name}.fmu"
            path.write_bytes(zf.read(comp.get("source")))
            md = read_model_description(str(path))
            variables[name] = {v.name: v for v in md.modelVariables}
            fmus[name] = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path), str(tmp / name)),
                                   modelIdentifier=md.coSimulation.modelIdentifier,
                                   instanceName=name)
    wires = [(k.get("startElement"), k.get("startConnector"), k.get("endElement"),
              k.get("endConnector")) for k in system.iterfind("ssd:Connections/ssd:Connection", NS)]
    vr = {(c, v): variables[c][v].valueReference for c in variables for v in variables[c]}

    def propagate(at_once=False):
        got = [fmus[ca].getReal([vr[ca, va]]) for ca, va, _, _ in wires] if at_once else None
        for k, (ca, va, cb, vb) in enumerate(wires):
            fmus[cb].setReal([vr[cb, vb]], got[k] if at_once else fmus[ca].getReal([vr[ca, va]]))

    for name, f in fmus.items():
        f.instantiate()
        f.setupExperiment(startTime=0.0)
        for var, (kind, value) in values.get(name, {}).items():
            accepts, setter = SETTERS[kind]
            assert variables[name][var].type in accepts, (name, var, kind)
            getattr(f, setter)([vr[name, var]], [value])
    for f in fmus.values():
        f.enterInitializationMode()
    propagate()
    for f in fmus.values():
        f.exitInitializationMode()
    rows = {f"{ca}.{va}": [] for ca, va, _, _ in wires}
    h = 1e-3
    for k in range(steps + 1):
        for ca, va, _, _ in wires:
            rows[f"{ca}.{va}"].append(fmus[ca].getReal([vr[ca, va]])[0])
        if k == steps:
            break
        for f in fmus.values():
            f.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)
        propagate(jacobi)
    for f in fmus.values():
        f.terminate()
        f.freeInstance()
    return {k: np.array(v) for k, v in rows.items()}


@pytest.fixture(scope="module")
def front_down(tmp_path_factory, parts):  # noqa: F811
    sc = Scenario(**CASE, ik_branch="front-down")
    ssp, _ = build_system(sc, tmp_path_factory.mktemp("front_down"), **parts)
    return sc, ssp


def test_every_binding_is_real_integer_or_boolean(front_down):
    _, ssp = front_down
    with zipfile.ZipFile(ssp) as zf:
        docs = {n: etree.fromstring(zf.read(n)) for n in zf.namelist()
                if n.endswith((".ssd", ".ssv"))}
    kinds = {}
    for name, doc in docs.items():
        for p in doc.iter(f"{{{NS['ssv']}}}Parameter"):
            assert len(p) == 1, (name, p.get("name"))
            kinds[(name, p.get("name"))] = _local(p[0])
    assert {k for k in kinds.values()} <= set(HOST_TYPES)
    # the branch is among them, in the .ssv and inline, as the FMU's number (2 = front-down)
    assert kinds[("resources/NFTSMC2.ssv", "reference.ik_branch")] == "Integer"
    assert kinds[("SystemStructure.ssd", "ik_branch")] == "Integer"
    values, errors = host_bindings(ssp)
    assert errors == [] and values["reference"]["ik_branch"] == ("Integer", 2)


def test_a_host_reading_only_real_integer_boolean_runs_the_experiment(front_down, tmp_path):
    """Measured: tau agrees with our master to 4.5e-13 N m over 0.3 s, q_d to 4.4e-16 rad;
    the nearest branch is pi rad away."""
    sc, ssp = front_down
    steps = round(sc.duration_s / sc.step_s)
    host = host_run(ssp, tmp_path, steps)
    master = simulate(sc, progress=False).signals
    nearest = simulate(Scenario(**CASE, ik_branch="nearest"), progress=False).signals
    q_d = np.column_stack([host[f"reference.q_d[{i}]"] for i in (1, 2, 3)])[:-1]
    tau = np.column_stack([host[f"law.tau[{i}]"] for i in (1, 2, 3)])[:-1]
    # the branch reached the reference: it is not the one the FMU starts with
    assert np.max(np.abs(master["q_d"] - nearest["q_d"])) > 0.1
    assert np.max(np.abs(q_d - master["q_d"])) <= 1e-12
    assert np.max(np.abs(tau - master["tau"])) <= 1e-9
    # and `fxsmc system run X.ssp` (its default schedule) ran the same, bit for bit
    ours = run_system(ssp)
    for name, series in host.items():
        assert np.array_equal(ours.values[name], series), name


def test_fmpys_own_ssp_reader_sees_the_same_bindings(front_down):
    """fmpy 0.3.32's read_ssd parses every binding type; our values are those it reads."""
    from fmpy.ssp.ssd import read_ssd

    _, ssp = front_down
    values, _ = host_bindings(ssp)
    ssd = read_ssd(str(ssp))
    seen = {}
    for b in ssd.system.parameterBindings:
        for ps in b.parameterValues:
            for p in ps.parameters:
                seen[p.name] = (p.type, p.value)
    assert seen["reference.ik_branch"] == ("Integer", "2")
    for comp, vs in values.items():
        for var, (kind, value) in vs.items():
            assert seen[f"{comp}.{var}"][0] == kind
            assert HOST_TYPES[kind](seen[f"{comp}.{var}"][1]) == value


def test_libcosim_loads_the_closed_loop_and_runs_the_branch_it_binds(front_down, tmp_path):
    """libcosim (libcosimpy 0.0.6; it aborts on an ssc:Enumeration connector and ignores
    FMI 2.0 Enumeration variables) loads the closed loop's .ssp, applies the Integer
    ik_branch from the reference's inline set, and runs it: the reference (no inputs, so no
    schedule matters) is our master's front-down q_d to 1e-12 rad, pi rad from the nearest
    branch's; its master transfers the connections in order at initialization and, after
    each step, all at once (the torque one step late from the second step on): tau equals
    that schedule run by this file's host to 1e-9 N m, and its first value, before any
    delay, is our master's tau(0) (the law's parameters and the branch's q_d reached it)."""
    pytest.importorskip("libcosimpy")
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimObserver import CosimObserver

    sc, ssp = front_down
    steps = round(sc.duration_s / sc.step_s)
    host = host_run(ssp, tmp_path, steps, jacobi=True)
    ex = CosimExecution.from_ssp_file(ssp_path=str(ssp), step_size=round(sc.step_s * 1e9))
    slaves = {s.name.decode(): s.index for s in ex.slave_infos()}
    assert set(slaves) == {"reference", "law", "plant"}
    refs = {c: {v.name.decode(): v.reference for v in ex.slave_variables(i)}
            for c, i in slaves.items()}
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    names = {"q_d": ("reference", "q_d"), "tau": ("law", "tau")}
    rows: dict[str, list] = {k: [] for k in names}
    for _ in range(steps):
        assert ex.step()
        for key, (comp, base) in names.items():
            rows[key].append(obs.last_real_values(
                slaves[comp], [refs[comp][f"{base}[{i}]"] for i in (1, 2, 3)]))
    assert obs.last_integer_values(slaves["reference"],
                                   [refs["reference"]["ik_branch"]]) == [2]
    got = {k: np.array(v) for k, v in rows.items()}      # rows at t_1 .. T
    master = simulate(sc, progress=False).signals
    nearest = simulate(Scenario(**CASE, ik_branch="nearest"), progress=False).signals
    assert np.max(np.abs(master["q_d"] - nearest["q_d"])) > 0.1
    assert np.max(np.abs(got["q_d"][:-1] - master["q_d"][1:])) <= 1e-12
    assert np.max(np.abs(got["tau"][0] - master["tau"][0])) <= 1e-9
    tau = np.column_stack([host[f"law.tau[{i}]"] for i in (1, 2, 3)])
    assert np.max(np.abs(got["tau"] - tau[:-1])) <= 1e-9
    # (that is not the experiment: the delayed torque moves away from our master's)
    assert np.max(np.abs(got["tau"][1:] - master["tau"][1:])) > 1e-3


def test_a_string_parameter_is_refused_naming_it():
    """A String binding (OMSimulator does not read it) is refused when the file is written."""
    from types import SimpleNamespace

    from fmus.system.model import SystemSpecError
    from fmus.system.ssp import _binding

    parent = etree.Element("parameters")
    with pytest.raises(SystemSpecError, match=r"parameter reference\.label: a String cannot "
                                              r"be bound for every SSP host"):
        _binding(parent, "reference.label", "label", SimpleNamespace(type="String"), "x")
    assert len(parent) == 0


def test_omsimulator_runs_the_front_down_case_as_our_master(request, tmp_path):
    """The real host, where it is installed (its command line, as fmus/README.md gives it).
    Never run here: OMSimulator's PyPI package (3.0.0.post198) is a source package whose
    build downloads the binaries from OpenModelica's build server, and Debian has no
    package."""
    import subprocess

    exe = shutil.which("OMSimulator")
    if exe is None:
        pytest.skip("OMSimulator is not installed (its PyPI package fetches its binaries "
                    "from OpenModelica's build server at install time; no Debian package)")
    sc, ssp = request.getfixturevalue("front_down")
    csv = tmp_path / "run.csv"
    proc = subprocess.run([exe, str(ssp), f"--stopTime={sc.duration_s}",
                           f"--resultFile={csv}"], capture_output=True, text=True,
                          timeout=600, cwd=tmp_path)
    log = proc.stdout + proc.stderr
    assert proc.returncode == 0 and "error" not in log.lower(), log
    import pandas as pd

    rows = pd.read_csv(csv)
    master = simulate(sc, progress=False)

    def column(name):
        hits = [c for c in rows.columns if c == name or c.endswith("." + name)]
        assert len(hits) == 1, (name, list(rows.columns))
        return rows[hits[0]].to_numpy()

    t = rows["time"].to_numpy()
    for i in (1, 2, 3):
        want = np.interp(t, master.t, master.signals["q_d"][:, i - 1])
        assert np.max(np.abs(column(f"reference.q_d[{i}]") - want)) <= 1e-6, i
