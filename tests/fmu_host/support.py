"""Helpers shared by tests/test_fmu*.py: FMUs built once per session, input sequences, runs.

Every FMU is built through `cosim.master.cached_fmu` into one cache directory per test
session, so the test modules share the builds.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

from controllers import build_law, named_params, params
from cosim.master import cached_fmu
from fmus.session import FMUSession
from plant.robot import TABLE2_ARM, generic_arm
from plant.urdf import write_urdf

LAWS = tuple(params.LAWS)  # every registered law, CTC included
PSETS = ("paper", "equal-gain")
H = 1e-3
HOST_DIR = Path(__file__).parent


def cache_dir(tmp_path_factory) -> Path:
    """The tests' FMU cache of this run: one for all pytest-xdist workers (their temporary
    directories share a parent), so that each FMU is built once (`filerules.build_once`)."""
    base = tmp_path_factory.getbasetemp()
    return (base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base) / "fmu-cache"


def urdf_text(n_dof: int = 3) -> str:
    return write_urdf(TABLE2_ARM if n_dof == 3 else generic_arm(n_dof))


def fmu_path(tmp_path_factory, law: str, pset: str = "paper", n_dof: int = 3) -> Path:
    return cached_fmu(law, urdf_text(n_dof), named_params(law, pset, n_dof=n_dof),
                      cache_dir=cache_dir(tmp_path_factory))


def functions(law: str, n_dof: int = 3):
    return build_law(law, urdf_text(n_dof))


def input_sequence(n: int, steps: int, h: float = H, seed: int = 0) -> np.ndarray:
    """(steps + 1, 5 n) inputs [q, dq, q_d, dq_d, ddq_d]: row 0 for initialization.

    A smooth reference and a measurement that converges to it with a small ripple: errors
    of both signs and both sides of |e1| = 1, like a closed loop, without a plant.
    """
    rng = np.random.default_rng(seed)
    t = np.arange(steps + 1)[:, None] * h
    w = np.linspace(0.5, 1.2, n)[None, :]
    phase = rng.uniform(0, np.pi, n)[None, :]
    q_d = 0.4 * np.sin(w * t + phase)
    dq_d = 0.4 * w * np.cos(w * t + phase)
    ddq_d = -0.4 * w**2 * np.sin(w * t + phase)
    e0 = rng.uniform(-1.5, 1.5, n)[None, :]
    e = e0 * np.exp(-0.8 * t) + 1e-3 * np.sin(37.0 * t + phase)
    de = -0.8 * e0 * np.exp(-0.8 * t) + 37e-3 * np.cos(37.0 * t + phase)
    return np.hstack([q_d + e, dq_d + de, q_d, dq_d, ddq_d])


def python_outputs(law: str, theta, u: np.ndarray, h: float = H, n_dof: int = 3):
    """[tau; diag] per step from CasADi's own evaluation (the PythonController convention)."""
    f = functions(law, n_dof)
    n = f.n_dof
    theta = np.asarray(theta, dtype=float)
    x = np.asarray(f.init(u[0, :n], u[0, n:2 * n], theta)).reshape(-1)
    out = []
    for k in range(1, u.shape[0]):
        uk = u[k]
        x_next, tau, diag = f.step(x, uk[:n], uk[n:2 * n], uk[2 * n:3 * n], uk[3 * n:4 * n],
                                   uk[4 * n:], (k - 1) * h, h, theta)
        out.append(np.concatenate([np.asarray(tau).ravel(), np.asarray(diag).ravel()]))
        x = np.asarray(x_next).reshape(-1)
    return np.array(out)


def names(session: FMUSession, causality: str) -> list[str]:
    return [v.name for v in session.md.modelVariables if v.causality == causality]


def initialise(session: FMUSession, u0, params: dict[str, float] | None = None) -> int:
    """setupExperiment, parameters, enter, inputs u0, exit; the exit status."""
    session.fmu.setupExperiment(startTime=0.0)
    if params:
        assert session.set_real(params) == 0
    session.fmu.enterInitializationMode()
    assert session.set_real(dict(zip(names(session, "input"), u0, strict=True))) == 0
    return session.status("fmi2ExitInitializationMode")


def run(session: FMUSession, u: np.ndarray, h: float = H, k0: int = 0) -> np.ndarray:
    """Drive an initialised session with rows u (set, get, doStep); the outputs per step."""
    fmu = session.fmu
    vin = [session.vr[n] for n in names(session, "input")]
    vout = [session.vr[n] for n in names(session, "output")]
    out = []
    for k, uk in enumerate(u):
        fmu.setReal(vin, list(uk))
        out.append(fmu.getReal(vout))
        fmu.doStep((k0 + k) * h, h)
    return np.array(out)


# fmpy's command line with every package of this project (and its numerical dependencies)
# made unimportable, in an environment whose PATH has no Python: an FMU that runs there
# needs nothing of ours but its binary
_ISOLATED_SIMULATE = """\
import sys
class Block:
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in BLOCKED:
            raise ImportError(f'{name} is blocked in this test')
BLOCKED = {'fmus', 'controllers', 'plant', 'cosim', 'reports', 'tests', 'casadi', 'adam',
           'pinocchio', 'pybullet'}
sys.meta_path.insert(0, Block())
from fmpy.cli import main
sys.argv = ['fmpy', 'simulate', sys.argv[1], '--stop-time', sys.argv[3],
            '--output-file', sys.argv[2]]
main()
"""


def fmpy_simulate_isolated(fmu: Path, tmp_path: Path, stop_time: float):
    """`fmpy simulate FMU` as above; (column names, rows (N, columns)) of its CSV result."""
    empty = tmp_path / "bin"
    empty.mkdir(exist_ok=True)
    env = {"PATH": str(empty), "LANG": "C", "HOME": str(tmp_path)}
    assert not any(shutil.which(p, path=env["PATH"]) for p in ("python", "python3"))
    out = tmp_path / f"{Path(fmu).stem}.csv"
    r = subprocess.run([sys.executable, "-I", "-c", _ISOLATED_SIMULATE, str(fmu), str(out),
                        repr(stop_time)], env=env, cwd=tmp_path, capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    lines = out.read_text().splitlines()
    header = [h.strip('"') for h in lines[0].split(",")]
    rows = np.array([[float(x) for x in ln.split(",")] for ln in lines[1:]])
    assert header[0] == "time" and np.all(np.isfinite(rows))
    return header, rows
