"""Values that were accepted without a word (new user's findings, item 13): an override
given twice (one flag is one override: refused, naming it), an export whose file name says
another format than --format (refused; without --format the name's suffix chooses). The
delay longer than the run is refused by the Scenario (tests/test_limits.py)."""

from __future__ import annotations

from pathlib import Path

import pytest

from fxsmc.cli import main


def _refused(argv, capsys, *names: str) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    for name in names:
        assert name in err, err


@pytest.mark.parametrize("head", [
    ["run", "--via", "python", "--duration", "0.5"],
    ["system", "build", "--law", "FxNTSMC", "--duration", "0.5"],
])
def test_an_override_given_twice_is_refused(head, tmp_path, capsys):
    out = tmp_path / ("run.mcap" if head[0] == "run" else "sys")
    _refused([*head, "--set", "beta=3", "--set", "beta=4", "--out", str(out)], capsys,
             "--set", "beta", "twice")
    assert not any(tmp_path.iterdir())


@pytest.fixture(scope="module")
def recording(tiny_recording) -> Path:
    return tiny_recording


@pytest.mark.parametrize("fmt, name", [("mat", "x.csv"), ("csv", "x.mat"),
                                       ("parquet", "x.csv")])
def test_export_refuses_a_name_of_another_format(fmt, name, recording, tmp_path, capsys):
    _refused(["export", str(recording), "--format", fmt, "--out", str(tmp_path / name)],
             capsys, "--format", fmt, name)
    assert not any(tmp_path.iterdir())


def test_export_without_format_follows_the_suffix(recording, tmp_path):
    import scipy.io

    assert main(["export", str(recording), "--out", str(tmp_path / "x.mat")]) == 0
    mat = scipy.io.loadmat(tmp_path / "x.mat")  # a MAT file, not CSV text named .mat
    assert mat["t"].shape[1] == 1 and mat["q"].shape[1] == 3
    assert main(["export", str(recording), "--out", str(tmp_path / "x.txt")]) == 0
    assert (tmp_path / "x.txt").read_text().startswith("t [s],")  # no known suffix: csv
