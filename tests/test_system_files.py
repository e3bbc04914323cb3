"""The system's files: a crafted .ssp cannot write outside the folder it is read into, and
`fxsmc system build` writes the .ssp and the system FMU like every other output
(reproducible bytes, the umask's mode, both files or neither).

Modes are compared with what a plain open() gives under the same umask (tests/file_modes.py:
0o027, neither mkstemp's 0600 nor a hard-coded 0644).
"""

from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

import pytest

from cosim.scenario import Scenario
from cosim.system_build import build_system
from fmus.system.archive import ZIP_DATE
from fmus.system.model import SystemSpecError
from fmus.system.ssp import SSD, check_ssp, read_ssp
from tests.file_modes import plain_mode
from tests.test_system import built, law_fmus  # noqa: F401 - the fixtures
from tests.test_system_cli import _run
from tests.test_system_loop import parts  # noqa: F401 - the fixture

SHORT = dict(law="FxNTSMC", params="paper", plant="reference", via="fmu", duration_s=0.05)


# -- a crafted .ssp -------------------------------------------------------------------------

def _craft(ssp: Path, out: Path, source: str, *, binding: bool = False,
           link: bool = False) -> Path:
    """A copy of the law-only test system whose component "b" (or, with `binding`, the
    root's parameter set) names `source`, with a member of that name; `link`: the member is
    a symbolic link to ../../../evil.fmu."""
    old = "resources/Test.ssv" if binding else "resources/NFTSMC1.fmu"
    with zipfile.ZipFile(ssp) as zin:
        # read first: writestr(ZipInfo) rewrites the offsets of the ZipInfo it is given
        members = {i.filename: zin.read(i.filename) for i in zin.infolist()}
    members[SSD] = members[SSD].replace(f'source="{old}"'.encode(),
                                        f'source="{source}"'.encode())
    with zipfile.ZipFile(out, "w") as zout:
        for name, data in members.items():
            zout.writestr(name, data)
        info = zipfile.ZipInfo(source)
        if link:
            info.external_attr = (stat.S_IFLNK | 0o777) << 16
            zout.writestr(info, "../../../evil.fmu")
        else:
            zout.writestr(info, members[old])
    return out


def _evil(root: Path) -> list[Path]:
    return [p for p in root.rglob("evil*") if p.is_file()]


@pytest.fixture
def outside(tmp_path) -> Path:
    """An absolute member name in a folder of its own (so that a write there shows)."""
    return tmp_path / "abs" / "evil.fmu"


CASES = {
    "parent": ("../evil.fmu", "climbs out with '..'"),
    "deeper": ("resources/../../evil.fmu", "climbs out with '..'"),
    "backslash": ("resources\\..\\..\\evil.fmu", "backslash"),
    "drive": ("C:/evil.fmu", "drive letter"),
}


@pytest.mark.parametrize("case", [*CASES, "absolute", "symlink", "binding"])
def test_a_source_that_leaves_the_archive_is_refused_and_nothing_written(built, tmp_path,  # noqa: F811
                                                                         outside, case):
    _, ssp, _ = built
    if case in CASES:
        source, reason = CASES[case]
    elif case == "absolute":
        source, reason = str(outside), "absolute path"
    elif case == "symlink":
        source, reason = "resources/evil.fmu", "is a symbolic link"
    else:
        source, reason = "../evil.ssv", "climbs out with '..'"
    crafted = _craft(ssp, tmp_path / "crafted.ssp", source, binding=case == "binding",
                     link=case == "symlink")
    work = tmp_path / "a" / "b" / "work"
    work.mkdir(parents=True)
    with pytest.raises(SystemSpecError) as err:
        read_ssp(crafted, work)
    msg = str(err.value)
    assert repr(source) in msg and reason in msg and "refused" in msg, msg
    assert len(msg.splitlines()) == 1
    assert list(work.iterdir()) == []           # checked before anything is extracted
    assert _evil(tmp_path) == []
    with pytest.raises(SystemSpecError, match="refused"):
        check_ssp(crafted)
    assert _evil(tmp_path) == []


@pytest.mark.parametrize("case", ["parent", "absolute"])
def test_the_cli_refuses_a_crafted_ssp_with_exit_2_and_one_line(built, tmp_path, outside,  # noqa: F811
                                                                monkeypatch, case):
    _, ssp, _ = built
    source = CASES["parent"][0] if case == "parent" else str(outside)
    crafted = _craft(ssp, tmp_path / "crafted.ssp", source)
    # the CLI reads into a temporary folder: put those under tmp_path, where a write shows
    (tmp_path / "tmp" / "t").mkdir(parents=True)
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "tmp" / "t"))
    out = tmp_path / "r.mcap"
    rc, err = _run(["system", "run", str(crafted), "--out", str(out)])
    assert rc == 2 and len(err.strip().splitlines()) == 1, err
    assert repr(source) in err and "refused" in err
    assert not out.exists() and _evil(tmp_path) == []


# -- the files of a build --------------------------------------------------------------------

def _guid(fmu: Path) -> str:
    from fmpy import read_model_description

    return read_model_description(str(fmu)).guid


def test_two_builds_give_the_same_bytes_and_the_guid_follows_the_content(tmp_path,
                                                                         parts):  # noqa: F811
    a = build_system(Scenario(**SHORT), tmp_path / "a", **parts)
    b = build_system(Scenario(**SHORT), tmp_path / "b", **parts)
    for x, y in zip(a, b, strict=True):
        assert x.read_bytes() == y.read_bytes(), x.name
    for path, first in zip(a, (SSD, "modelDescription.xml"), strict=True):
        with zipfile.ZipFile(path) as zf:
            infos = zf.infolist()
        names = [i.filename for i in infos]
        assert names[0] == first and names[1:] == sorted(names[1:])
        assert {i.date_time for i in infos} == {ZIP_DATE}
        for i in infos:
            mode = stat.S_IMODE(i.external_attr >> 16)
            assert mode == (0o755 if "binaries" in i.filename.split("/") else 0o644), i
    fmu = a[1]
    with zipfile.ZipFile(fmu) as zf:
        token = json.loads(zf.read("resources/container.json"))["instantiationToken"]
    assert token == _guid(fmu)
    other = build_system(Scenario(**SHORT, uncertainty_scale=0.3), tmp_path / "c", **parts)
    assert _guid(other[1]) != _guid(fmu)
    proc = subprocess.run([str(Path(sys.executable).parent / "fmpy"), "validate", str(fmu)],
                          capture_output=True, text=True)
    assert proc.returncode == 0 and "No problems found" in proc.stdout, proc.stdout


def test_the_system_files_follow_the_umask(tmp_path, umask, parts):  # noqa: F811
    plain = plain_mode(tmp_path)
    assert plain == 0o640
    for path in build_system(Scenario(**SHORT), tmp_path / "out", **parts):
        assert stat.S_IMODE(path.stat().st_mode) == plain, path.name


def _fail_on(monkeypatch, target: Path) -> list[int]:
    """os.replace raises OSError the first time it would put a file at `target`."""
    real, calls = os.replace, []

    def replace(src, dst, *a, **kw):
        if Path(dst) == target and not calls:
            calls.append(1)
            raise OSError(28, "No space left on device (injected)", str(dst))
        return real(src, dst, *a, **kw)

    monkeypatch.setattr(os, "replace", replace)
    return calls


def test_a_failure_on_the_second_file_keeps_the_previous_pair(tmp_path, monkeypatch,
                                                              parts):  # noqa: F811
    out = tmp_path / "out"
    before = {p.name: p.read_bytes() for p in build_system(Scenario(**SHORT), out, **parts)}
    calls = _fail_on(monkeypatch, out / "FxNTSMC-system.fmu")
    with pytest.raises(OSError, match="injected"):
        build_system(Scenario(**SHORT, uncertainty_scale=0.3), out, **parts)
    assert calls == [1]
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_a_failure_on_the_second_file_leaves_neither(tmp_path, monkeypatch,
                                                     parts):  # noqa: F811
    out = tmp_path / "out"
    out.mkdir()
    calls = _fail_on(monkeypatch, out / "FxNTSMC-system.fmu")
    with pytest.raises(OSError, match="injected"):
        build_system(Scenario(**SHORT), out, **parts)
    assert calls == [1]
    assert list(out.iterdir()) == []


# -- sources that name a folder, another source's folder, or another spelling of a file ----

SPELLINGS = {
    "dot": (".", "empty or '.' path segment"),
    "double-slash": ("resources//FxNTSMC.fmu", "empty or '.' path segment"),
    "dot-segment": ("resources/./FxNTSMC.fmu", "empty or '.' path segment"),
    "trailing-slash": ("resources/NFTSMC1.fmu/", "empty or '.' path segment"),
    "inside-another": ("resources/FxNTSMC.fmu/x.fmu", "lies inside source"),
}


@pytest.mark.parametrize("case", SPELLINGS)
def test_a_source_that_is_a_folder_or_another_spelling_is_refused(built, tmp_path,  # noqa: F811
                                                                  case):
    """Before: "." and a source inside another raised IsADirectoryError / NotADirectoryError
    (a traceback); "resources//FxNTSMC.fmu" was written over component a's FMU, so a ran
    b's law without a word."""
    _, ssp, _ = built
    source, reason = SPELLINGS[case]
    crafted = _craft(ssp, tmp_path / "crafted.ssp", source)
    work = tmp_path / "work"
    work.mkdir()
    with pytest.raises(SystemSpecError) as err:
        read_ssp(crafted, work)
    msg = str(err.value)
    assert repr(source) in msg and reason in msg and "refused" in msg, msg
    assert len(msg.splitlines()) == 1
    assert list(work.iterdir()) == []


@pytest.mark.parametrize("case", ["dot", "inside-another"])
def test_the_cli_refuses_a_folder_source_with_exit_2_and_one_line(built, tmp_path,  # noqa: F811
                                                                  case):
    _, ssp, _ = built
    source = SPELLINGS[case][0]
    crafted = _craft(ssp, tmp_path / "crafted.ssp", source)
    out = tmp_path / "r.mcap"
    rc, err = _run(["system", "run", str(crafted), "--out", str(out)])
    assert rc == 2 and len(err.strip().splitlines()) == 1, err
    assert repr(source) in err and "refused" in err and not out.exists()


def test_an_unwritable_member_is_one_line_not_a_traceback(built, tmp_path):  # noqa: F811
    """An OSError while a member is written (here: a folder already where the file goes)."""
    from fmus.system.archive import extract_member

    _, ssp, _ = built
    (tmp_path / "resources" / "FxNTSMC.fmu").mkdir(parents=True)
    with zipfile.ZipFile(ssp) as zf, pytest.raises(SystemSpecError, match="cannot be "
                                                   "written to .*; refused"):
        extract_member(zf, zf.getinfo("resources/FxNTSMC.fmu"), tmp_path)


def test_a_component_declared_twice_is_refused(built, tmp_path):  # noqa: F811
    """Before: the second "b" replaced the first in a dict, and the file was accepted."""
    import re

    from tests.test_system import _rewrite

    _, ssp, _ = built

    def twice(name, data):
        if name != SSD:
            return data
        comp = re.search(rb'<ssd:Component name="b".*?</ssd:Component>', data, re.S).group(0)
        return data.replace(comp, comp + b"\n" + comp)

    crafted = _rewrite(ssp, tmp_path / "twice.ssp", edit=twice)
    work = tmp_path / "work"
    work.mkdir()
    with pytest.raises(SystemSpecError) as err:
        read_ssp(crafted, work)
    assert "component 'b' is declared twice" in str(err.value)
    assert len(str(err.value).splitlines()) == 1 and list(work.iterdir()) == []


def test_the_guid_follows_what_is_written_not_only_the_inputs(built, tmp_path,  # noqa: F811
                                                              monkeypatch):
    """Before: the GUID hashed the spec, so a change to the code that writes the model
    description (here: its description attribute) kept the GUID of other bytes."""
    import uuid

    from fmus.system import container

    system, _, fmu = built
    guid = _guid(fmu)
    assert uuid.UUID(guid.strip("{}")).version == 8
    # the GUID is the hash of the written members with the GUID put back to the placeholder
    with zipfile.ZipFile(fmu) as zf:
        members = [(i.filename, zf.read(i).replace(guid.encode(),
                                                   container.PLACEHOLDER_GUID.encode()))
                   for i in zf.infolist()]
        token = json.loads(zf.read("resources/container.json"))["instantiationToken"]
    assert container.content_guid(members) == guid == token
    same = container.write_system_fmu(system, tmp_path / "same.fmu")
    assert _guid(same) == guid
    real = container._model_description

    def described(*a, **kw):
        md = real(*a, **kw)
        md.set("description", md.get("description") + " (changed)")
        return md

    monkeypatch.setattr(container, "_model_description", described)
    other = container.write_system_fmu(system, tmp_path / "other.fmu")
    assert _guid(other) != guid


# -- a crash between the two renames -----------------------------------------------------------

_KILLED_BUILD = """
import json, os, sys
from pathlib import Path
from cosim.scenario import Scenario
from cosim.system_build import build_system
out, parts, scale = Path(sys.argv[1]), json.loads(sys.argv[2]), float(sys.argv[3])
target, real = out / "FxNTSMC-system.fmu", os.replace
def replace(src, dst, *a, **kw):
    if Path(dst) == target:
        os._exit(137)               # as a SIGKILL: no except, no finally runs
    return real(src, dst, *a, **kw)
os.replace = replace
build_system(Scenario(**json.loads(sys.argv[4]), uncertainty_scale=scale), out, **parts)
"""


def test_a_build_killed_between_the_renames_is_detected_and_the_next_build_repairs_it(
        tmp_path, parts):  # noqa: F811
    """Before: the new .ssp beside the old system FMU ran without a word, and the hidden
    `.previous` links and the `.fxsmc-system-*` folder stayed for good."""
    from cosim.system_build import pair_mismatch
    from fxsmc.system_cli import system_metadata

    out = tmp_path / "out"
    old = build_system(Scenario(**SHORT), out, **parts)
    old_fmu = old[1].read_bytes()
    proc = subprocess.run([sys.executable, "-c", _KILLED_BUILD, str(out),
                           json.dumps({k: str(v) for k, v in parts.items()}), "0.3",
                           json.dumps(SHORT)], capture_output=True, text=True,
                          cwd=Path(__file__).resolve().parents[1])
    assert proc.returncode == 137, proc.stderr
    # the state a kill leaves: the new .ssp, the old system FMU, the hidden leftovers
    assert old[1].read_bytes() == old_fmu and old[0].is_file()
    hidden = sorted(p.name for p in out.iterdir() if p.name.startswith("."))
    assert any(n.endswith(".previous") for n in hidden), hidden
    assert any(n.startswith(".fxsmc-system-") for n in hidden), hidden
    # both commands see that the two files are not one build: exit 2, one line
    for path in old:
        assert "not one build" in pair_mismatch(path, system_metadata(path))
        rc, err = _run(["system", "run", str(path), "--out", str(tmp_path / "r.mcap")])
        assert rc == 2 and len(err.strip().splitlines()) == 1 and "not one build" in err, err
    assert not (tmp_path / "r.mcap").exists()
    # the next build puts the pair in place and removes every leftover
    new = build_system(Scenario(**SHORT, uncertainty_scale=0.3), out, **parts)
    assert sorted(p.name for p in out.iterdir()) == sorted(p.name for p in new)
    fresh = build_system(Scenario(**SHORT, uncertainty_scale=0.3), tmp_path / "fresh", **parts)
    for a, b in zip(new, fresh, strict=True):
        assert a.read_bytes() == b.read_bytes(), a.name
    for path in new:
        assert pair_mismatch(path, system_metadata(path)) is None


def test_atomic_output_fsyncs_the_file_before_the_rename(tmp_path, monkeypatch):
    """Before: atomic_output renamed without an fsync, so a crash could leave the new name
    on a file whose bytes had not reached the disk."""
    from filerules import atomic_output

    events = []
    real_fsync, real_replace = os.fsync, os.replace
    monkeypatch.setattr(os, "fsync", lambda fd: (events.append(("fsync", os.readlink(
        f"/proc/self/fd/{fd}"))), real_fsync(fd))[1])
    monkeypatch.setattr(os, "replace", lambda a, b: (events.append(("replace", str(a))),
                                                     real_replace(a, b))[1])
    with atomic_output(tmp_path / "x.bin") as tmp:
        tmp.write_bytes(b"data")
    assert [e[0] for e in events] == ["fsync", "replace"]
    assert events[0][1] == events[1][1] == str(tmp)
