"""An output that cannot be written is refused before the work (new user's findings, item
6): a folder where nothing can be created (/proc), a parent that is a file, a folder without
write permission. One line naming the path, exit 2, nothing simulated or written; one rule
for every subcommand (`filerules.output_problem`)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from filerules import output_problem
from fxsmc.cli import main

AFILE = "afile"  # an existing file, taken as a folder by the output's path


@pytest.fixture(scope="module")
def recording(tiny_recording) -> Path:
    return tiny_recording


def _commands(out: str, recording: Path) -> dict[str, list[str]]:
    return {
        "run": ["run", "--via", "python", "--duration", "0.5", "--out", f"{out}/x.mcap"],
        "system run": ["system", "run", "none.ssp", "--out", f"{out}/x.mcap"],
        "system build": ["system", "build", "--law", "NFTSMC2", "--duration", "0.5",
                         "--out", f"{out}/sys"],
        "urdf": ["urdf", "--out", f"{out}/arm.urdf"],
        "export": ["export", str(recording), "--format", "csv", "--out", f"{out}/run.csv"],
        "monte-carlo": ["monte-carlo", "--law", "NFTSMC2", "--samples", "1", "--duration",
                        "2.1", "--out", f"{out}/mc"],
        "fmu build": ["fmu", "build", "--law", "NFTSMC2", "--out", f"{out}/fmus"],
    }


COMMANDS = ("run", "system run", "system build", "urdf", "export", "monte-carlo", "fmu build")


def _refused(argv, capsys, path_named: str) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert path_named in err, err
    assert "Traceback" not in err


@pytest.mark.parametrize("command", COMMANDS)
def test_a_folder_where_nothing_can_be_created_is_refused(command, recording, capsys):
    _refused(_commands("/proc", recording)[command], capsys, "/proc")


@pytest.mark.parametrize("command", COMMANDS)
def test_a_parent_that_is_a_file_is_refused(command, recording, tmp_path, capsys):
    (tmp_path / AFILE).write_text("not a folder")
    before = sorted(tmp_path.rglob("*"))
    _refused(_commands(str(tmp_path / AFILE), recording)[command], capsys,
             str(tmp_path / AFILE))
    assert sorted(tmp_path.rglob("*")) == before


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes through permission bits: the "
                    "read-only folder is writable to it (the /proc and file-as-parent cases "
                    "stand for it)")
@pytest.mark.parametrize("command", COMMANDS)
def test_a_read_only_folder_is_refused(command, recording, tmp_path, capsys):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        _refused(_commands(str(ro), recording)[command], capsys, str(ro))
        assert not any(ro.iterdir())
    finally:
        ro.chmod(0o755)


def test_the_rule_itself(tmp_path):
    (tmp_path / AFILE).write_text("x")
    assert output_problem("--out", tmp_path / "new" / "deeper" / "x.mcap") is None
    assert "is a file" in output_problem("--out", tmp_path / AFILE / "deeper" / "x.mcap")
    assert "/proc" in output_problem("--out", "/proc/x.mcap")
    assert "source folder" in output_problem("--out", Path(__file__).parent / "x.mcap")
    assert not any(p.name.startswith(".") for p in tmp_path.iterdir())  # no probe left
    assert not (tmp_path / "new").exists()  # nothing created to find out
