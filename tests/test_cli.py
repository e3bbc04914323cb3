"""The `fxsmc` command line as a user meets it: help, happy paths, bad input, exit codes."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from fxsmc.cli import main
from plant.robot import TABLE2_ARM
from plant.urdf import write_urdf


def _fxsmc(*args: str, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "fxsmc.cli", *args], capture_output=True,
                          text=True, cwd=cwd)


@pytest.mark.parametrize("sub", [[], ["urdf"], ["run"], ["metrics"]])
def test_every_subcommand_has_help(sub, capsys):
    with pytest.raises(SystemExit) as info:
        main([*sub, "--help"])
    assert info.value.code == 0
    assert "usage: fxsmc" in capsys.readouterr().out


def test_urdf_writes_the_table2_arm(tmp_path, capsys):
    out = tmp_path / "robot" / "arm3.urdf"
    assert main(["urdf", "--out", str(out)]) == 0
    assert out.read_text() == write_urdf(TABLE2_ARM)
    assert main(["urdf", "--out", str(tmp_path)]) == 2  # a directory
    assert "is a directory" in capsys.readouterr().err


def test_run_and_metrics(tmp_path):
    out = tmp_path / "run.mcap"
    r = _fxsmc("run", "--law", "NFTSMC2", "--duration", "2.5", "--out", str(out),
               "--no-progress")
    assert r.returncode == 0, r.stderr
    assert out.is_file() and "wrote" in r.stdout
    m = _fxsmc("metrics", str(out))
    assert m.returncode == 0, m.stderr
    data = json.loads(m.stdout)  # stdout is exactly one JSON object
    for key in ("rmse_ex", "rmse_ey", "rmse_ez", "rmse_e1", "rmse_e2", "rmse_e3", "settle_s",
                "peak_tau", "chattering", "observer_rmse"):
        assert key in data
    assert len(data["peak_tau"]) == 3 and data["observer_rmse"] is None
    assert data["law"] == "NFTSMC2" and data["status"] == "completed"
    assert data["window_s"][0] == 2.0


@pytest.mark.parametrize("args, fragment", [
    (["--scale", "1.5"], "--scale: 1.5 must satisfy"),
    (["--step", "0"], "--step: must be a finite number > 0"),
    (["--substeps", "0"], "--substeps: must be an integer >= 1"),
    (["--q0", "1,2"], "--q0 '1,2': expected 3 numbers"),
    (["--q0", "1,x,2"], "--q0 '1,x,2': expected comma-separated numbers"),
    (["--law", "PID"], "invalid choice: 'PID'"),
    (["--set", "beta=2"], "FxNTSMC.beta = 2 violates the rule: beta > 2"),
    (["--set", "beta"], "expected NAME=VALUE"),
    (["--set", "nope=1"], "has no parameter 'nope'"),
    (["--duration", "nan"], "--duration: must be a finite number > 0"),
])
def test_run_rejects_bad_input_without_writing(tmp_path, args, fragment):
    out = tmp_path / "run.mcap"
    r = _fxsmc("run", *args, "--out", str(out))
    assert r.returncode == 2
    assert fragment in r.stderr
    assert "Traceback" not in r.stderr
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_metrics_rejects_a_missing_or_broken_file(tmp_path):
    r = _fxsmc("metrics", str(tmp_path / "none.mcap"))
    assert r.returncode == 2 and "no such file" in r.stderr
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"\x89MCAP0\r\n" + b"\0" * 100)
    r = _fxsmc("metrics", str(bad))
    assert r.returncode == 2 and str(bad) in r.stderr and "Traceback" not in r.stderr


def test_a_diverging_run_exits_3_and_keeps_its_recording(tmp_path):
    out = tmp_path / "run.mcap"
    r = _fxsmc("run", "--law", "NFTSMC1", "--set", "K1=5000", "--duration", "1", "--out",
               str(out), "--no-progress")
    assert r.returncode == 3, r.stderr
    assert "diverged" in r.stderr and "Traceback" not in r.stderr
    assert out.is_file()
    m = json.loads(_fxsmc("metrics", str(out)).stdout)
    assert m["status"] == "diverged" and "max_velocity_rps" in m["reason"]
    assert all(m[k] is None for k in ("rmse_ex", "rmse_e1", "settle_s", "peak_tau"))


def test_run_via_python_and_via_fmu_write_the_same_torques(tmp_path):
    from cosim.recording import read_run

    paths = {}
    for via in ("python", "fmu"):
        paths[via] = tmp_path / f"{via}.mcap"
        r = _fxsmc("run", "--via", via, "--duration", "0.5", "--out", str(paths[via]),
                   "--no-progress")
        assert r.returncode == 0, r.stderr
    a, b = (read_run(p)["/control"] for p in paths.values())
    assert a.equals(b)


def test_ros1_and_json_recordings_give_the_same_metrics(tmp_path):
    outs = {}
    for enc in ("json", "ros1"):
        outs[enc] = tmp_path / f"{enc}.mcap"
        r = _fxsmc("run", "--law", "FxNTSMC", "--duration", "2.5", "--encoding", enc,
                   "--out", str(outs[enc]), "--no-progress")
        assert r.returncode == 0, r.stderr
    m = {enc: json.loads(_fxsmc("metrics", str(p), "--window", "0.5,2.5").stdout)
         for enc, p in outs.items()}
    assert m["json"] == m["ros1"]
    assert outs["ros1"].stat().st_size < outs["json"].stat().st_size


def test_metrics_into_a_closed_pipe_is_quiet(tmp_path):
    out = tmp_path / "run.mcap"
    assert _fxsmc("run", "--duration", "0.5", "--out", str(out), "--no-progress").returncode == 0
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}  # stdout buffered
    r = subprocess.run(["bash", "-o", "pipefail", "-c",
                        f"{sys.executable} -m fxsmc.cli metrics {out} --window 0,0.5 | true"],
                       capture_output=True, text=True, env=env)
    assert "Traceback" not in r.stderr and "BrokenPipe" not in r.stderr, r.stderr
    assert r.returncode == 0, r.stderr
