"""PyBulletPlant's substep loop in C, on PyBullet's own physics (`_native_plant.c`).

    lib = load_library()                        # compiled on first use, then cached
    client = NativeClient(urdf, ...)            # a DIRECT connection of its own
    client.reset(q0, dq0); client.step(tau, t0, h, substeps, disturbance)

Why: a 20 s run at h = 1 ms with 10 substeps is 200 000 internal steps; in Python each costs
a motor command, a step, a state read and the disturbance, ~10 us of which the engine's
physics is under 3 us. In C the same loop costs about 1.6 times the engine alone (engine-side
substepping, numSubSteps); most of the difference is the state read after every step, which
the disturbance needs and the engine only hands out through a full actual-state request.

The library links against the pybullet extension module by path (with an rpath), so it
calls the very Bullet code that `import pybullet` runs, and is loaded into the process that
has imported pybullet (one copy of the module). It is built with the system C compiler
($CC, else gcc, else cc) into `$FXSMC_NATIVE_CACHE`, else `<repo>/results/native/` in a
source checkout, else `~/.cache/fxsmc/native` (`filerules.cache_dir`), under a
key hashing the C source, the flags and the pybullet module (path, version, size, mtime):
another pybullet means another build. Builds go to a temporary file that is renamed into
place, so concurrent processes may build at the same time.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from functools import cache
from importlib import metadata
from pathlib import Path

import numpy as np

from filerules import atomic_output, build_once, cache_dir

SOURCE = Path(__file__).with_name("_native_plant.c")
CACHE_ENV = "FXSMC_NATIVE_CACHE"
ABI_VERSION = 1  # FX_ABI_VERSION in _native_plant.c
# No fast-math and no FMA contraction: the disturbance must round exactly as
# PaperDisturbance.values does in Python.
CFLAGS = ("-std=c99", "-O2", "-fno-fast-math", "-ffp-contract=off", "-fPIC",
          "-fvisibility=hidden", "-Wall", "-Wextra")
LDFLAGS = ("-shared", "-Wl,-z,defs")

# return codes of _native_plant.c
OK = 0
NONFINITE_TORQUE = 1
_ERRORS = {
    -1: "an argument was rejected",
    -2: "the native PyBullet client is not connected",
    -3: "a command to the physics server got no answer",
    -4: "the URDF could not be loaded",
    -5: "the URDF loaded with other joints than the Python client sees",
    -6: "the engine did not report the joint state",
    -7: "out of memory",
}


class NativeBuildError(RuntimeError):
    """The native substep loop could not be compiled or loaded; the message says why."""


class NativeError(RuntimeError):
    """A call into the native substep loop failed (other than a refused torque)."""


def default_cache_dir() -> Path:
    """$FXSMC_NATIVE_CACHE; else results/native/ of the source checkout this module is in;
    else (an installed package) ~/.cache/fxsmc/native (`filerules.cache_dir`)."""
    return cache_dir(env=CACHE_ENV, checkout="results/native", user="native")


# What PyBullet's C module prints when Python loads it (its build date; on stderr in the
# pinned version, on stdout in some others).
PYBULLET_BANNER = b"pybullet build time:"


@contextmanager
def without_pybullet_banner() -> Iterator[None]:
    """Run the block with file descriptors 1 and 2 going to temporary files, then write what
    each received back to where it went before, less the lines that start with
    PYBULLET_BANNER.

    The banner comes from C (printf), below Python's sys.stdout and sys.stderr, so it can
    only be caught at the descriptor; C's stdio buffers are flushed on both sides of the
    swap so that nothing written before the block is lost and nothing of the block's leaks
    out later. Only the banner is dropped: any other output, errors included, still shows.
    """
    libc = ctypes.CDLL(None)
    sys.stdout.flush()
    sys.stderr.flush()
    libc.fflush(None)
    saved: dict[int, tuple[int, object]] = {}
    try:
        for fd in (1, 2):
            try:
                keep = os.dup(fd)
            except OSError:  # no such stream: nothing to keep clean
                continue
            tmp = tempfile.TemporaryFile()
            os.dup2(tmp.fileno(), fd)
            saved[fd] = (keep, tmp)
        yield
    finally:
        libc.fflush(None)
        for fd, (keep, tmp) in saved.items():
            os.dup2(keep, fd)
            os.close(keep)
            tmp.seek(0)
            kept = b"".join(line for line in tmp.read().splitlines(keepends=True)
                            if not line.startswith(PYBULLET_BANNER))
            tmp.close()
            if kept:
                os.write(fd, kept)


def import_pybullet():
    """The `pybullet` module, imported (once) without its build-time banner on stdout."""
    if "pybullet" not in sys.modules:
        with without_pybullet_banner():
            import pybullet  # noqa: F401
    return sys.modules["pybullet"]


def pybullet_module() -> Path:
    pybullet = import_pybullet()

    return Path(pybullet.__file__).resolve()


def find_compiler() -> str:
    candidates = [os.environ["CC"]] if os.environ.get("CC") else ["gcc", "cc"]
    for name in candidates:
        path = shutil.which(name)
        if path:
            return path
    raise NativeBuildError(
        f"no C compiler found (tried {', '.join(candidates)}): the native PyBullet substep "
        f"loop is compiled on first use; install gcc (e.g. apt-get install gcc) or set CC, "
        f"or construct the plant with native=False to use the Python loop")


def cache_key() -> str:
    so = pybullet_module()
    st = so.stat()
    try:
        version = metadata.version("pybullet")
    except metadata.PackageNotFoundError:
        version = "unknown"
    h = hashlib.sha256(SOURCE.read_bytes())
    for part in (*CFLAGS, *LDFLAGS, os.environ.get("CC", ""), str(so), version,
                 str(st.st_size), str(st.st_mtime_ns)):
        h.update(b"\0" + part.encode())
    return h.hexdigest()[:20]


def build(target: Path) -> Path:
    """Compile `_native_plant.c` against the pybullet module into `target` (atomically)."""
    compiler = find_compiler()
    so = pybullet_module()
    with atomic_output(target, mode=0o777) as tmp:
        cmd = [compiler, *CFLAGS, *LDFLAGS, "-o", str(tmp), str(SOURCE),
               f"-L{so.parent}", f"-l:{so.name}", f"-Wl,-rpath,{so.parent}", "-lm"]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            detail = "\n".join((proc.stderr or proc.stdout).strip().splitlines()[:20])
            raise NativeBuildError(f"compiling {SOURCE.name} failed ({Path(compiler).name} "
                                   f"exit {proc.returncode}):\n{detail}")
    return target


def library_path(cache_dir: str | Path | None = None) -> Path:
    """The compiled library for this source and this pybullet, built if not cached."""
    root = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    try:
        path = build_once(root / cache_key() / "libfxsmc_native_plant.so", build)
    except OSError as exc:  # an unwritable cache, a vanished compiler, ...
        raise NativeBuildError(f"building the native substep loop under {root} failed: "
                               f"{exc}; set {CACHE_ENV} to a writable directory, or use "
                               "native=False") from exc
    return path


_P = ctypes.c_void_p
_I = ctypes.c_int
_D = ctypes.c_double


@cache
def load_library(cache_dir: str | None = None) -> ctypes.PyDLL:
    """The native loop, compiled if needed and loaded once per process."""
    import_pybullet()  # the library must bind to the module Python already uses

    path = library_path(cache_dir)
    try:
        # PyDLL keeps the GIL during the call: no other thread can drive pybullet's shared
        # Bullet code (profiler, allocators) while a step runs.
        lib = ctypes.PyDLL(str(path))
    except OSError as exc:
        raise NativeBuildError(f"could not load {path}: {exc}") from exc
    lib.fx_abi_version.restype = _I
    if lib.fx_abi_version() != ABI_VERSION:
        raise NativeBuildError(f"{path} has ABI {lib.fx_abi_version()}, expected {ABI_VERSION}")
    lib.fx_create.restype = _P
    lib.fx_create.argtypes = [ctypes.c_char_p, _I, _D, _D, _D, _I, _P, _P, _P, _I, _I, _I, _D,
                              ctypes.POINTER(_I)]
    lib.fx_destroy.restype = None
    lib.fx_destroy.argtypes = [_P]
    lib.fx_reset.restype = _I
    lib.fx_reset.argtypes = [_P, _P, _P]
    lib.fx_get_state.restype = _I
    lib.fx_get_state.argtypes = [_P, _P, _P]
    lib.fx_step.restype = _I
    lib.fx_step.argtypes = [_P, _P, _D, _D, _I, _P, _P, _P, _P, _D, _D, _D, _P, _P, _P, _P, _P,
                            ctypes.POINTER(_I)]
    return lib


def _ptr(a: np.ndarray) -> int:
    return a.ctypes.data


class NativeClient:
    """One native DIRECT client holding the arm, and the buffers of its step call.

    The arm is set up as PyBulletPlant does with its stepping workarounds on (fixed base,
    the given URDF flags, velocity motors off, zero damping, gravity, raised maximum joint
    velocity, collision masks cleared); TORQUE_CONTROL is sent before every internal step.
    joints, q_index, u_index: the revolute joints and their qIndex/uIndex (pb.getJointInfo).
    """

    def __init__(self, urdf_path: str | Path, *, urdf_flags: int, gravity_z: float,
                 joints, q_index, u_index, n_links: int, velocity_mode: int,
                 torque_mode: int, max_joint_velocity: float,
                 cache_dir: str | Path | None = None) -> None:
        self._lib = load_library(None if cache_dir is None else str(cache_dir))
        self.n = n = len(joints)
        if not (len(q_index) == len(u_index) == n):
            raise ValueError("joints, q_index and u_index must have one entry per joint")
        arrays = [np.ascontiguousarray(a, dtype=np.intc) for a in (joints, q_index, u_index)]
        err = _I(0)
        handle = self._lib.fx_create(str(urdf_path).encode(), int(urdf_flags), 0.0, 0.0,
                                     float(gravity_z), n, *(_ptr(a) for a in arrays),
                                     int(n_links), int(velocity_mode), int(torque_mode),
                                     float(max_joint_velocity), ctypes.byref(err))
        if not handle:
            raise NativeError(f"native PyBullet client: {_ERRORS.get(err.value, err.value)}")
        self._h = handle
        self.q = np.zeros(n)
        self.dq = np.zeros(n)
        self._tau = np.zeros(n)
        self._bad = _I(-1)
        self._bad_ref = ctypes.byref(self._bad)
        self._q_ptr, self._dq_ptr, self._tau_ptr = _ptr(self.q), _ptr(self.dq), _ptr(self._tau)
        # fx_step without argtypes (a new function object): every argument but t0, h and
        # substeps prebuilt as a ctypes object, rebuilt when a buffer or the disturbance
        # changes; argtypes' per-call conversion of 18 arguments is gone
        self._fx_step = self._lib["fx_step"]
        self._fx_step.restype = _I
        self._capacity = 0
        self._ensure(16)
        self._dist, self._dist_arrays = None, []
        self._dist_args = (None, None, None, None, 0.0, 0.0, 0.0)
        self._read()

    @classmethod
    def like(cls, cid: int, body: int, joints, urdf_path, *, gravity_z: float,
             max_joint_velocity: float) -> NativeClient:
        """A native client holding the arm that body `body` of pybullet client `cid` holds
        (its revolute `joints`), set up as PyBulletPlant sets it up with every workaround."""
        pb = import_pybullet()
        info = [pb.getJointInfo(body, j, physicsClientId=cid) for j in joints]
        client = cls(urdf_path, urdf_flags=pb.URDF_USE_INERTIA_FROM_FILE, gravity_z=gravity_z,
                     joints=joints, q_index=[i[3] for i in info], u_index=[i[4] for i in info],
                     n_links=pb.getNumJoints(body, physicsClientId=cid),
                     velocity_mode=pb.VELOCITY_CONTROL, torque_mode=pb.TORQUE_CONTROL,
                     max_joint_velocity=max_joint_velocity)
        # The native client reads q and dq at the qIndex/uIndex of the Python client's body:
        # distinct values read back in place show that both bodies index alike.
        probe = np.arange(1.0, client.n + 1.0)
        client.reset(0.1 * probe, -0.2 * probe)
        if not (np.array_equal(client.q, 0.1 * probe) and np.array_equal(client.dq, -0.2 * probe)):
            client.close()
            raise RuntimeError("the native client's joint layout differs from the Python "
                               "client's")
        return client

    # one allocation per substeps size, not per step
    def _ensure(self, substeps: int) -> None:
        if substeps <= self._capacity:
            return
        self._capacity = substeps
        self.tau_applied = np.zeros((substeps, self.n))
        self.q_hist = np.zeros((substeps, self.n))
        self.dq_hist = np.zeros((substeps, self.n))
        self._applied_ptr = _ptr(self.tau_applied)
        self._qh_ptr, self._dqh_ptr = _ptr(self.q_hist), _ptr(self.dq_hist)
        self._bind_args()

    def _bind_args(self) -> None:
        """The ctypes arguments of fx_step but t0, h and substeps (see __init__)."""
        V = ctypes.c_void_p
        dist = getattr(self, "_dist_args", (None, None, None, None, 0.0, 0.0, 0.0))
        self._args_head = (V(self._h), V(self._tau_ptr))
        self._args_tail = (*(None if p is None else V(p) for p in dist[:4]),
                           *(_D(v) for v in dist[4:]), V(self._q_ptr), V(self._dq_ptr),
                           V(self._applied_ptr))
        self._args_hist = (V(self._qh_ptr), V(self._dqh_ptr), self._bad_ref)
        self._args_nohist = (None, None, self._bad_ref)

    def _check(self, rc: int) -> None:
        if rc != OK:
            raise NativeError(f"native PyBullet client: {_ERRORS.get(rc, rc)}")

    def _read(self) -> None:
        self._check(self._lib.fx_get_state(self._h, self._q_ptr, self._dq_ptr))

    def reset(self, q0, dq0) -> None:
        q0 = np.ascontiguousarray(q0, dtype=float)
        dq0 = np.ascontiguousarray(dq0, dtype=float)
        if q0.shape != (self.n,) or dq0.shape != (self.n,):
            raise ValueError(f"q0 and dq0 must have {self.n} entries")
        self._check(self._lib.fx_reset(self._h, _ptr(q0), _ptr(dq0)))
        self._read()

    def _set_disturbance(self, dist) -> None:
        """Convert the disturbance's coefficients once per disturbance object. It is held
        here, so `is` cannot mistake a new object for a collected one."""
        if dist is None:
            args = (None, None, None, None, 0.0, 0.0, 0.0)
            arrays = []
        else:
            arrays = [np.ascontiguousarray(getattr(dist, name), dtype=float)
                      for name in ("coulomb_nm", "viscous_nms", "modulated_nms", "cubic_nm")]
            if any(a.shape != (self.n,) for a in arrays):
                raise ValueError(f"the disturbance has {len(arrays[0])} joints, the arm {self.n}")
            args = (*(_ptr(a) for a in arrays), float(dist.omega_rps), float(dist.phase_rad),
                    float(dist.scale))
        self._dist, self._dist_arrays, self._dist_args = dist, arrays, args
        self._bind_args()

    def step(self, tau, t0: float, h: float, substeps: int, dist=None, *,
             history: bool = False) -> int | None:
        """One communication step; None, or the internal step whose torque was not finite.

        After it, `q`, `dq` hold the state; `tau_applied[:substeps]` the torque of every
        internal step; with `history`, `q_hist`, `dq_hist[:substeps]` the state at the
        start of each. A refused step leaves the engine in the state before it.
        `dist`: a PaperDisturbance (its coefficients are used, not its code) or None.
        """
        if substeps > self._capacity:
            self._ensure(substeps)
        if dist is not self._dist:
            self._set_disturbance(dist)
        if len(tau) != self.n:
            raise ValueError(f"tau must have {self.n} entries, got {len(tau)}")
        self._tau[:] = tau  # a preallocated buffer: no per-call ctypes pointer object
        rc = self._fx_step(*self._args_head, _D(t0), _D(h), _I(substeps), *self._args_tail,
                           *(self._args_hist if history else self._args_nohist))
        if rc == NONFINITE_TORQUE:
            self._read()
            return self._bad.value
        if rc != OK:
            self._check(rc)
        return None

    def close(self) -> None:
        h, self._h = getattr(self, "_h", None), None
        if h:
            self._lib.fx_destroy(h)

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass


__all__ = ["NativeClient", "NativeBuildError", "NativeError", "load_library", "library_path",
           "default_cache_dir"]
