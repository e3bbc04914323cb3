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
    (["--dq0", "1,2"], "--dq0 '1,2': expected 3 numbers, got 2"),
    (["--dq0", "0,inf,0"], "--dq0 '0,inf,0': every value must be finite"),
    (["--ik-branch", "sideways"], "invalid choice: 'sideways'"),
    (["--urdf", "nowhere.urdf"], "--urdf nowhere.urdf: no such file"),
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


@pytest.mark.parametrize("argv, usage, unknown", [
    (["run", "--parms", "paper", "--out", "x.mcap"], "usage: fxsmc run ", "--parms paper"),
    (["metrics", "a.mcap", "--windw", "1,2"], "usage: fxsmc metrics ", "--windw 1,2"),
    (["fmu", "build", "--law", "FxNTSMC", "--out", "d", "--lw"], "usage: fxsmc fmu build ",
     "--lw"),
])
def test_an_unknown_option_shows_the_usage_of_its_subcommand(argv, usage, unknown, capsys,
                                                            tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith(usage), err
    assert f"unrecognized arguments: {unknown}" in err
    assert list(tmp_path.iterdir()) == []


def test_a_misspelt_option_gets_a_suggestion(capsys):
    with pytest.raises(SystemExit):
        main(["run", "--parms", "paper", "--out", "x.mcap"])
    assert "did you mean --params?" in capsys.readouterr().err


def test_the_run_summary_names_the_overrides(tmp_path):
    out = tmp_path / "run.mcap"
    r = _fxsmc("run", "--via", "python", "--duration", "0.05", "--set", "beta=3", "--set",
               "omega=2", "--out", str(out), "--no-progress")
    assert r.returncode == 0, r.stderr
    assert "FxNTSMC (paper, beta=3, omega=2)" in r.stdout


def test_a_run_prints_only_its_summary_on_stdout(tmp_path):
    """PyBullet's C module prints "pybullet build time: ..." on stdout when it loads; a run
    on the PyBullet plant shows its one summary line and nothing else."""
    out = tmp_path / "run.mcap"
    r = _fxsmc("run", "--via", "python", "--plant", "pybullet", "--duration", "0.05",
               "--out", str(out), "--no-progress")
    assert r.returncode == 0, r.stderr
    assert "build time" not in r.stdout + r.stderr
    assert r.stdout.splitlines() == [ln for ln in r.stdout.splitlines() if ln.startswith("wrote")]
    assert len(r.stdout.splitlines()) == 1


def test_the_banner_filter_keeps_everything_else(capfd):
    """What C code writes to fd 1 or 2 around the import, other than the banner, shows."""
    import os

    from plant.native import without_pybullet_banner

    with without_pybullet_banner():
        os.write(1, b"before\npybullet build time: Jan  1 2000 00:00:00\nafter\n")
        os.write(2, b"pybullet build time: Jan  1 2000 00:00:00\nan error\n")
    out, err = capfd.readouterr()
    assert out == "before\nafter\n" and err == "an error\n"


def test_ik_branch_picks_the_reference_branch(tmp_path):
    from cosim.parts import reference_for
    from cosim.recording import read_run
    from cosim.scenario import Scenario
    from plant.robot import TABLE2_ARM

    out = tmp_path / "run.mcap"
    r = _fxsmc("run", "--via", "python", "--plant", "reference", "--ik-branch", "back-down",
               "--duration", "0.01", "--out", str(out), "--no-progress")
    assert r.returncode == 0, r.stderr
    ref = read_run(out)["/reference"]
    q_d0 = ref[["q_d[1]", "q_d[2]", "q_d[3]"]].to_numpy()[0]
    want = {b: reference_for(Scenario(ik_branch=b), TABLE2_ARM).sample([0.0])[0][0]
            for b in ("nearest", "back-down")}
    assert (q_d0 == want["back-down"]).all()
    assert abs(want["back-down"] - want["nearest"]).max() > 0.1  # a different branch


def test_a_urdf_arm_built_as_an_fmu_runs_from_the_cli(tmp_path, arm6_urdf):
    """`fxsmc fmu build --urdf` then `fxsmc run --urdf --fmu`: the 6-DOF arm from the file,
    its q0 and dq0, the joint-sine reference; the same torques as the in-process run of the
    generated arm6 scenario (the same URDF) and as `--via python --urdf`."""
    from cosim.loop import simulate
    from cosim.recording import read_run
    from cosim.scenario import Scenario

    fmu_dir = tmp_path / "fmu"
    b = _fxsmc("fmu", "build", "--law", "NFTSMC1", "--urdf", str(arm6_urdf), "--out",
               str(fmu_dir))
    assert b.returncode == 0, b.stderr
    q0 = (0.3, 0.2, 0.1, -0.1, -0.2, -0.3)
    dq0 = (0.1, 0.0, -0.1, 0.0, 0.05, 0.0)
    common = ["--law", "NFTSMC1", "--urdf", str(arm6_urdf), "--q0", ",".join(map(str, q0)),
              "--dq0", ",".join(map(str, dq0)), "--duration", "0.2", "--no-progress"]
    runs = {"fmu": ["--fmu", str(fmu_dir / "NFTSMC1.fmu")], "python": ["--via", "python"]}
    control = {}
    for name, extra in runs.items():
        out = tmp_path / f"{name}.mcap"
        r = _fxsmc("run", *common, *extra, "--out", str(out))
        assert r.returncode == 0, r.stderr
        data = read_run(out)
        js = data["/joint_state"]
        assert list(js.columns) == ["t", *(f"q[{i}]" for i in range(1, 7)),
                                    *(f"dq[{i}]" for i in range(1, 7))]
        assert tuple(js.iloc[0, 1:7]) == q0 and tuple(js.iloc[0, 7:13]) == dq0
        control[name] = data["/control"]
    assert control["fmu"].equals(control["python"])
    direct = simulate(Scenario(law="NFTSMC1", robot="arm6", reference="joint-sine",
                               ic="custom", q0_rad=q0, dq0_rps=dq0, duration_s=0.2,
                               via="python"))
    assert (control["python"][[f"tau[{i}]" for i in range(1, 7)]].to_numpy()
            == direct.signals["tau"]).all()


@pytest.mark.parametrize("extra, fragment", [
    (["--q0", "1,2,3"], "--q0 '1,2,3': expected 6 numbers, got 3"),
    (["--dq0", "0,0,0"], "--dq0 '0,0,0': expected 6 numbers, got 3"),
    (["--ic", "paper"], "--ic paper: the paper's p(0) is for the 3-joint Table 2 arm"),
    (["--ik-branch", "front-up"], "--ik-branch front-up: only for the Table 2 arm"),
])
def test_run_with_a_urdf_rejects_bad_values(tmp_path, arm6_urdf, extra, fragment):
    out = tmp_path / "run.mcap"
    r = _fxsmc("run", "--urdf", str(arm6_urdf), *extra, "--out", str(out))
    assert r.returncode == 2, r.stderr
    assert fragment in r.stderr and "Traceback" not in r.stderr
    assert list(tmp_path.iterdir()) == []


def test_run_rejects_a_bad_urdf_or_a_mismatched_fmu(tmp_path, arm6_urdf):
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'/></robot>")
    r = _fxsmc("run", "--urdf", str(bad), "--out", str(tmp_path / "a.mcap"))
    assert r.returncode == 2 and f"--urdf {bad}:" in r.stderr, r.stderr
    fmu_dir = tmp_path / "fmu3"
    assert _fxsmc("fmu", "build", "--law", "NFTSMC2", "--out", str(fmu_dir)).returncode == 0
    r = _fxsmc("run", "--law", "NFTSMC2", "--urdf", str(arm6_urdf), "--fmu",
               str(fmu_dir / "NFTSMC2.fmu"), "--out", str(tmp_path / "b.mcap"))
    assert r.returncode == 2, r.stderr
    assert "an FMU for 3 joints; the arm has 6" in r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.urdf", "fmu3"]


@pytest.mark.slow  # a timed sweep: run by .ci/run
def test_bench_sweep_shows_progress_per_finished_job():
    """`fxsmc bench` times whole sweeps through Snakemake: it reports each finished job (and
    the runs among them) as Snakemake finishes it, instead of minutes of silence."""
    import re
    from pathlib import Path

    import yaml

    from fxsmc.bench_sweep import timed_sweep

    repo = Path(__file__).resolve().parents[1]
    cfg = yaml.safe_load((repo / "workflows/smoke.yaml").read_text())
    cfg["defaults"].update(duration_s=0.05, via="python", plant="reference")
    cfg["studies"]["paper_case"]["laws"] = ["NFTSMC1", "NFTSMC2"]
    lines: list[str] = []
    dt, size_mb = timed_sweep(cfg, 1, log=lines.append, label="tiny")
    progress = [re.fullmatch(r"  tiny: (\d+)/(\d+) jobs, (\d+)/2 runs done, \d+ s", ln)
                for ln in lines]
    assert all(progress), lines
    done = [int(m[1]) for m in progress]
    total = {int(m[2]) for m in progress}
    assert len(total) == 1 and done == list(range(1, total.pop() + 1))  # one line per job
    assert int(progress[-1][3]) == 2 and [int(m[3]) for m in progress] == sorted(
        int(m[3]) for m in progress)
    assert dt > 0 and size_mb > 0
