"""A new user's bad input and what the command line tells them (NEWUSER_FINDINGS items 7,
10, 11, 12, 14): one line naming the value, exit 2, nothing written, no traceback; and
summary lines that say what ran."""

from __future__ import annotations

import zipfile

import pytest

from fxsmc.cli import main


def _refused(capsys, argv, *fragments, out=None) -> str:
    """Run `fxsmc argv` in process: exit 2, one line on stderr holding every fragment, no
    traceback, `out` (if given) not written. Returns the line."""
    rc = main(argv)
    err = capsys.readouterr().err.strip()
    assert rc == 2, err
    assert len(err.splitlines()) == 1, err
    assert "Traceback" not in err
    for f in fragments:
        assert f in err, err
    if out is not None:
        assert not out.exists()
    return err


@pytest.fixture(scope="module")
def fmus_dir(tmp_path_factory):
    """A law FMU (NFTSMC2), the plant and the reference FMU, built once for the module."""
    from fmus.build import build_component_fmu, build_fmu
    from plant.robot import TABLE2_ARM
    from plant.urdf import write_urdf

    d = tmp_path_factory.mktemp("fmus")
    text = write_urdf(TABLE2_ARM)
    build_fmu("NFTSMC2", text, d / "NFTSMC2.fmu")
    build_component_fmu("plant", text, d / "Plant.fmu")
    build_component_fmu("reference", text, d / "Reference.fmu")
    return d


def _rewrite(src, dst, change) -> None:
    """Copy the FMU `src` to `dst`, each member's bytes through change(name, data) (None:
    leave the member out)."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for info in zin.infolist():
            data = change(info.filename, zin.read(info.filename))
            if data is not None:
                zout.writestr(info, data)


# -- item 7: tracebacks on bad input ------------------------------------------------------

def test_monte_carlo_config_that_is_not_a_mapping(tmp_path, capsys):
    cfg = tmp_path / "x.yaml"
    cfg.write_text("just a string\n")
    out = tmp_path / "mcb"
    _refused(capsys, ["monte-carlo", "--law", "NFTSMC2", "--samples", "2", "--config",
                      str(cfg), "--out", str(out)], f"--config {cfg}", "mapping", out=out)


def test_run_fmu_whose_library_cannot_be_loaded(tmp_path, capsys, fmus_dir):
    bad = tmp_path / "badso.fmu"
    _rewrite(fmus_dir / "NFTSMC2.fmu", bad,
             lambda n, b: bytes(len(b)) if n.endswith(".so") else b)
    out = tmp_path / "o.mcap"
    _refused(capsys, ["run", "--law", "NFTSMC2", "--duration", "0.1", "--fmu", str(bad),
                      "--out", str(out), "--no-progress"],
             f"--fmu {bad}", "cannot be loaded", "binaries/linux64/NFTSMC2.so", out=out)


def test_run_fmu_without_a_binary_for_this_platform(tmp_path, capsys, fmus_dir):
    bare = tmp_path / "nobin.fmu"
    _rewrite(fmus_dir / "NFTSMC2.fmu", bare,
             lambda n, b: None if n.startswith("binaries/") else b)
    out = tmp_path / "o.mcap"
    line = _refused(capsys, ["run", "--law", "NFTSMC2", "--duration", "0.1", "--fmu",
                             str(bare), "--out", str(out), "--no-progress"],
                    f"--fmu {bare}", "binaries/linux64", "fxsmc fmu build", "sources",
                    out=out)
    assert "Cannot find shared library" not in line


def test_run_longer_than_the_paper_circle_stays_in_reach(tmp_path, capsys):
    """The drifting circle leaves the reachable workspace at t = 199.7 s: --duration 250 is
    refused before the run, naming --duration and the time, as --circle-drift is."""
    out = tmp_path / "long.mcap"
    line = _refused(capsys, ["run", "--duration", "250", "--via", "python", "--out",
                             str(out), "--no-progress"], "--duration", "out of reach",
                    out=out)
    assert "t = 199.7" in line
    assert "--circle-drift" not in line.partition(":")[0]  # the flag the user gave, only


# -- item 10: the wrong kind of FMU -------------------------------------------------------

@pytest.mark.parametrize("option, given, kind, whose", [
    ("--reference-fmu", "Plant.fmu", "reference", "the plant's: modelName Plant"),
    ("--plant-fmu", "NFTSMC2.fmu", "plant", "a law's: modelName NFTSMC2"),
    ("--plant-fmu", "Reference.fmu", "plant", "the reference's: modelName Reference"),
])
def test_system_build_names_the_wrong_kind_of_fmu(tmp_path, capsys, fmus_dir, option, given,
                                                   kind, whose):
    out = tmp_path / "sb"
    line = _refused(capsys, ["system", "build", "--law", "FxNTSMC", "--duration", "0.5",
                             option, str(fmus_dir / given), "--out", str(out)],
                    f"{option} {fmus_dir / given}: not a {kind} FMU", whose, out=out)
    assert ".fxsmc-system-" not in line and "component '" not in line


def test_run_fmu_of_the_plant_is_not_a_law_fmu(tmp_path, capsys, fmus_dir):
    out = tmp_path / "o.mcap"
    line = _refused(capsys, ["run", "--fmu", str(fmus_dir / "Plant.fmu"), "--out", str(out)],
                    "not a law FMU", "the plant's: modelName Plant", out=out)
    assert "0 joints" not in line


# -- item 11: a check that could not run is not [ok] --------------------------------------

def test_validate_counts_a_check_that_could_not_run_as_failed(tmp_path, capsys, fmus_dir):
    bad = tmp_path / "badso.fmu"
    _rewrite(fmus_dir / "NFTSMC2.fmu", bad,
             lambda n, b: bytes(len(b)) if n.endswith(".so") else b)
    assert main(["fmu", "validate", str(bad)]) == 2
    lines = capsys.readouterr().out.splitlines()
    i = next(k for k, ln in enumerate(lines) if "no Python needed" in ln)
    assert lines[i].strip().startswith("[FAIL]"), lines[i]
    detail = lines[i + 1]
    assert "could not check" in detail and "nm -D" in detail, detail
    assert "\n" not in detail and len(detail) < 300
    # the good FMU's check still runs and passes
    assert main(["fmu", "validate", str(fmus_dir / "NFTSMC2.fmu")]) == 0
    out = capsys.readouterr().out
    assert "[ok]   no Python needed: ldd: " in out and "could not" not in out
