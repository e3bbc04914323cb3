"""`fxsmc export`: a recording's time series as CSV (and MATLAB .mat, Parquet), checked
against the recording decoded by the mcap library itself, not by our reader."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

REPO = Path(__file__).resolve().parents[1]
SERIES = ("/joint_state", "/reference", "/control", "/observer", "/uncertainty", "/ee")


def _fxsmc(*args: str, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "fxsmc.cli", *args], capture_output=True,
                          text=True, cwd=cwd)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The same short run recorded as JSON and as ros1."""
    d = tmp_path_factory.mktemp("export")
    out = {}
    for enc in ("json", "ros1"):
        out[enc] = d / f"{enc}.mcap"
        r = _fxsmc("run", "--via", "python", "--plant", "reference", "--duration", "0.03",
                   "--encoding", enc, "--out", str(out[enc]), "--no-progress")
        assert r.returncode == 0, r.stderr
    return out


def _by_mcap_library(path: Path) -> dict[str, list[dict]]:
    """Every JSON message of the time-series channels, decoded with mcap's reader + json."""
    from mcap.reader import make_reader

    msgs: dict[str, list[dict]] = {}
    with open(path, "rb") as fh:
        for _schema, channel, message in make_reader(fh).iter_messages(log_time_order=True):
            if channel.topic in SERIES:
                msgs.setdefault(channel.topic, []).append(json.loads(message.data))
    return msgs


def test_csv_read_back_equals_the_recording_read_by_the_mcap_library(runs, tmp_path):
    csv = tmp_path / "run.csv"
    r = _fxsmc("export", str(runs["json"]), "--format", "csv", "--out", str(csv))
    assert r.returncode == 0, r.stderr
    table = pd.read_csv(csv)
    msgs = _by_mcap_library(runs["json"])
    assert set(msgs) == set(SERIES)
    units = {"q": "rad", "dq": "rad/s", "q_d": "rad", "dq_d": "rad/s", "ddq_d": "rad/s^2",
             "tau": "N m", "s": "-", "a_cmd": "rad/s^2", "v2_hat": "rad/s",
             "delta_hat": "rad/s^2", "delta": "rad/s^2", "ddq": "rad/s^2", "x": "m", "x_d": "m"}
    expected = {"t [s]": [m["t"] for m in msgs["/joint_state"]]}
    for topic in SERIES:
        assert [m["t"] for m in msgs[topic]] == expected["t [s]"]
        for name in (k for k in msgs[topic][0] if k != "t"):
            for i in range(len(msgs[topic][0][name])):
                expected[f"{name}[{i + 1}] [{units[name]}]"] = [m[name][i] for m in msgs[topic]]
    assert list(table.columns) == list(expected)  # t first, channel order, units in the header
    for col, values in expected.items():
        assert table[col].to_numpy().tolist() == values, col  # bit for bit
    assert len(table) == 30


def test_both_encodings_export_the_same_bytes_and_mat_holds_the_same_values(runs, tmp_path):
    from scipy.io import loadmat

    from cosim.recording import read_run

    for enc in ("json", "ros1"):
        assert _fxsmc("export", str(runs[enc]), "--out", str(tmp_path / f"{enc}.csv")
                      ).returncode == 0
    assert (tmp_path / "json.csv").read_bytes() == (tmp_path / "ros1.csv").read_bytes()
    mat = tmp_path / "run.mat"
    r = _fxsmc("export", str(runs["ros1"]), "--format", "mat", "--out", str(mat))
    assert r.returncode == 0, r.stderr
    m = loadmat(mat)
    frames = read_run(runs["ros1"])
    js = frames["/joint_state"]
    assert (m["t"][:, 0] == js["t"].to_numpy()).all()
    assert (m["q"] == js[["q[1]", "q[2]", "q[3]"]].to_numpy()).all()
    ctl = frames["/control"]
    assert (m["tau"] == ctl[["tau[1]", "tau[2]", "tau[3]"]].to_numpy()).all()
    assert str(m["units"]["tau"][0, 0][0]) == "N m"


def test_parquet_when_pyarrow_is_there_else_a_one_line_refusal(runs, tmp_path):
    out = tmp_path / "run.parquet"
    r = _fxsmc("export", str(runs["ros1"]), "--format", "parquet", "--out", str(out))
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        assert r.returncode == 2 and "needs pyarrow" in r.stderr
        assert len(r.stderr.strip().splitlines()) == 1 and not out.exists()
        return
    assert r.returncode == 0, r.stderr
    csv = tmp_path / "run.csv"
    assert _fxsmc("export", str(runs["ros1"]), "--out", str(csv)).returncode == 0
    pd.testing.assert_frame_equal(pd.read_parquet(out),
                                  pd.read_csv(csv))


def test_bad_input_is_one_line_exit_2_and_nothing_written(runs, tmp_path):
    not_mcap = tmp_path / "notes.mcap"
    not_mcap.write_text("not a recording\n")
    truncated = tmp_path / "cut.mcap"
    truncated.write_bytes(runs["ros1"].read_bytes()[:5000])
    before = sorted(p.name for p in tmp_path.iterdir())
    cases = [
        ([str(tmp_path / "missing.mcap")], "no such file"),
        ([str(runs["ros1"]), "--format", "xlsx"], "--format xlsx: not one of csv, mat, parquet"),
        ([str(not_mcap)], "not an MCAP file"),
        ([str(truncated)], "truncated"),
    ]
    for args, fragment in cases:
        r = _fxsmc("export", *args, "--out", str(tmp_path / "out.csv"))
        assert r.returncode == 2, (args, r.stderr)
        assert fragment in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == before
    r = _fxsmc("export", str(runs["ros1"]), "--out", "fmus/run.csv", cwd=REPO)
    assert r.returncode == 2 and "inside the project's source folder fmus/" in r.stderr
    assert not (REPO / "fmus/run.csv").exists()
