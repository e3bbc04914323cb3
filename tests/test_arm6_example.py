"""The README's 6-DOF example: `fxsmc urdf --dof 6`, then runs on that arm that complete.

The paper's friction and external torque are sized for Table 2's 15-34 kg links; on the
generated arm's 1.6-4 kg links (and its roll joints of a few 1e-3 kg m^2) they are more than
any of the three laws' switching gains can dominate, so on an arm other than Table 2 they are
off by default (`Scenario.disturbance_model`, reports/deviations.py)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from cosim.loop import simulate
from cosim.parts import disturbance_for
from cosim.scenario import Scenario
from plant.disturbance import PaperDisturbance
from plant.robot import TABLE2_ARM, generic_arm
from plant.urdf import write_urdf

LAWS_SETS = [(law, ps) for law in ("FxNTSMC", "NFTSMC1", "NFTSMC2")
             for ps in ("paper", "equal-gain")]


def _fxsmc(*args: str, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "fxsmc.cli", *args], capture_output=True,
                          text=True, cwd=cwd)


def test_urdf_dof_writes_the_generated_arm_and_3_is_table_2(tmp_path):
    for n in (1, 6, 12):
        out = tmp_path / f"arm{n}.urdf"
        r = _fxsmc("urdf", "--dof", str(n), "--out", str(out))
        assert r.returncode == 0, r.stderr
        assert out.read_text() == write_urdf(generic_arm(n))
    r = _fxsmc("urdf", "--dof", "3", "--out", str(tmp_path / "arm3.urdf"))
    assert r.returncode == 0 and "Table 2" in r.stdout
    assert (tmp_path / "arm3.urdf").read_text() == write_urdf(TABLE2_ARM)
    assert _fxsmc("urdf", "--out", str(tmp_path / "a.urdf")).returncode == 0
    assert (tmp_path / "a.urdf").read_text() == write_urdf(TABLE2_ARM)


@pytest.mark.parametrize("args, fragment", [
    (["--dof", "0"], "--dof 0: must be 1 ... 99"),
    (["--dof", "100"], "--dof 100: must be 1 ... 99"),
    (["--dof", "x"], "invalid int value"),
])
def test_urdf_dof_rejects_bad_values(tmp_path, args, fragment):
    r = _fxsmc("urdf", *args, "--out", str(tmp_path / "a.urdf"))
    assert r.returncode == 2 and fragment in r.stderr and "Traceback" not in r.stderr
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("cmd", [
    ["urdf", "--dof", "6", "--out", "fmus/arm6.urdf"],
    ["run", "--duration", "0.01", "--out", "plant/run.mcap"],
    ["fmu", "build", "--law", "NFTSMC1", "--out", "fmus"],
    ["system", "build", "--law", "NFTSMC1", "--out", "cosim/sys"],
])
def test_outputs_inside_a_source_folder_are_refused(cmd):
    """`--out fmus` wrote the FMU into the package `fmus/` itself."""
    from filerules import REPO_ROOT

    before = sorted(p.name for p in (REPO_ROOT / cmd[-1].split("/")[0]).iterdir())
    r = _fxsmc(*cmd, cwd=REPO_ROOT)
    assert r.returncode == 2, r.stderr
    assert "inside the project's source folder" in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert sorted(p.name for p in (REPO_ROOT / cmd[-1].split("/")[0]).iterdir()) == before


def test_the_disturbance_is_the_papers_on_table_2_and_off_elsewhere_unless_asked():
    assert disturbance_for(Scenario(), 3) == PaperDisturbance()  # as before, bit for bit
    six = dict(robot="arm6", reference="joint-sine")
    off = disturbance_for(Scenario(**six), 6)
    assert off(0.3, np.ones(6), np.ones(6)).tolist() == [0.0] * 6
    on = disturbance_for(Scenario(**six, disturbance_model="paper"), 6)
    assert on.modulated_nms == (2.5, 2.3, 3.5, 2.5, 2.3, 3.5)  # joint i takes joint i mod 3's
    own = disturbance_for(Scenario(**six, friction_viscous_nms=(0.1,) * 6), 6)
    assert own.viscous_nms == (0.1,) * 6 and own.cubic_nm == (0.0,) * 6
    assert disturbance_for(Scenario(disturbance_model="none"), 3)(
        1.0, np.ones(3), np.ones(3)).tolist() == [0.0] * 3


def test_the_readme_example_runs_on_the_generated_arm(tmp_path):
    """The README's commands (short): urdf --dof 6, then fxsmc run --urdf on it."""
    urdf = tmp_path / "arm6.urdf"
    assert _fxsmc("urdf", "--dof", "6", "--out", str(urdf)).returncode == 0
    out = tmp_path / "arm6.mcap"
    r = _fxsmc("run", "--law", "NFTSMC1", "--urdf", str(urdf), "--via", "python",
               "--duration", "0.5", "--out", str(out), "--no-progress")
    assert r.returncode == 0, r.stderr
    m = _fxsmc("metrics", str(out), "--window", "0.1,0.5")
    assert m.returncode == 0 and '"status": "completed"' in m.stdout


@pytest.mark.slow
@pytest.mark.parametrize("plant", ["pybullet", "reference"])
@pytest.mark.parametrize("law, params", LAWS_SETS)
def test_every_law_and_set_completes_the_full_horizon_on_the_six_joint_arm(law, params, plant):
    """Over the example's whole 20 s (the paper's horizon) no run diverges; with the paper's
    disturbance applied unscaled each of them did, within 0.6-3.1 s. (FxNTSMC with the
    paper's gains does not converge on Table 2's arm either: its bound is looser.)"""
    r = simulate(Scenario(law=law, params=params, robot="arm6", reference="joint-sine",
                          ic="on-path", plant=plant, via="python"), progress=False)
    assert r.completed, r.reason
    assert r.t[-1] == pytest.approx(19.999)
    err = np.abs(r.signals["q"] - r.signals["q_d"])[-2000:].max()
    print(f"{law} {params} {plant}: max |e| over the last 2 s {err:.3g} rad")
    assert err < (1.0 if (law, params) == ("FxNTSMC", "paper") else 0.05)


@pytest.mark.parametrize("sub", [["urdf"], ["export"], ["monte-carlo"]])
def test_the_new_commands_have_help(sub):
    r = _fxsmc(*sub, "--help")
    assert r.returncode == 0 and f"usage: fxsmc {sub[0]}" in r.stdout
