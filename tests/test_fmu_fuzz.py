"""Fuzzing the FMUs at the FMI 2.0 boundary through fmpy (issue 7, item 5).

Random call sequences -- good and bad inputs (finite, huge, tiny, +-0, NaN, +-Inf), parameter
values inside and outside their rules (controllers/params.py), communication points and
step sizes of every kind, FMU states (own, of another instance of this FMU, of another FMU,
serialized and corrupted; never a freed one, which no host may pass) and calls that FMI 2.0
forbids -- run against the real binaries,
and every call is checked against an independent model of the documented behaviour
(fmus/README.md, "Behaviour at the boundary"):

- the status of every call, never fmi2Fatal/fmi2Pending; refusals are logged, and the
  parameter messages are Python's own (`controllers.params.violations`);
- after every call, the instance's whole state (mode, time, step, every variable, the
  observer state) read through fmi2GetFMUstate + fmi2SerializeFMUstate, which has no side
  effect on the instance: it must equal the model's, bit for bit, and the outputs must be
  finite. The model evaluates the law with CasADi (`controllers.build_law`), so the outputs
  are checked too, not only their finiteness;
- the host's allocateMemory/freeMemory count the FMU's memory: nothing may be left allocated
  after fmi2FreeInstance (the states the host did not free included), and nothing freed
  twice.

The sequences run in a worker subprocess (`python -m tests.test_fmu_fuzz --worker`): a crash
of the FMU is a test failure naming the signal, the seed and the call sequence, and
Hypothesis then shrinks the sequence (restarting the worker). Seed: FXSMC_FUZZ_SEED, a
number, or `random` for a new one; 20 by default, so that a run is the same run every
time. The seed is printed with the statistics of every run and with every failure. The
default run does a few hundred sequences; the `slow` tests ten times as many.

The model follows the glue where FMI 2.0 leaves room: inputs may be set in the instantiated
state (the FMI 2.0 table allows only `initial = exact/approx` variables there; FMI 3.0 and
fmpy's `settable_in_instantiated` allow inputs, the glue accepts them), the instance stays
usable after a refused call, and fmi2GetStatus & co. answer fmi2Discard. A state belongs
to the instance that made it (fmus/README.md): another instance's state is refused, also by
an instance of the same FMU.
"""

from __future__ import annotations

import ctypes
import dataclasses
import math
import os
import pickle
import random
import select
import struct
import subprocess
import sys
import time
from collections import Counter
from functools import cache
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, seed, settings
from hypothesis import strategies as st

from tests.fmu_host import support

OK, WARNING, DISCARD, ERROR, FATAL, PENDING = 0, 1, 2, 3, 4, 5
INSTANTIATED, INIT, STEP, TERMINATED = 1, 2, 4, 8  # the glue's mode bits (fxsmc_fmi2.c)
ANY = INSTANTIATED | INIT | STEP | TERMINATED
STATUS_NAMES = {0: "OK", 1: "Warning", 2: "Discard", 3: "Error", 4: "Fatal", 5: "Pending"}
MODE_NAMES = {INSTANTIATED: "instantiated", INIT: "initialization mode", STEP: "step mode",
              TERMINATED: "terminated"}
LAST_SUCCESSFUL_TIME, TERMINATED_KIND = 2, 3  # fmi2StatusKind

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_FUZZ_SEED = 20


def fuzz_seed(value: str | None) -> int:
    """FXSMC_FUZZ_SEED: unset or empty, the default seed; `random`, a new one; else a number."""
    if not value:
        return DEFAULT_FUZZ_SEED
    if value.strip().lower() == "random":
        return random.SystemRandom().randrange(2**32)
    return int(value)


FUZZ_SEED = fuzz_seed(os.environ.get("FXSMC_FUZZ_SEED"))
EXAMPLES = {"FxNTSMC": 150, "NFTSMC1": 75, "NFTSMC2": 75, "CTC": 75}  # call sequences per law
SCALE = float(os.environ.get("FXSMC_FUZZ_SCALE", "1"))  # e.g. 0.1 for a quick look
SLOW_FACTOR = 10
MAX_OPS = 60
SEQUENCE_TIMEOUT_S = 120.0
MEMORY_CYCLES = (100, 1000)
RSS_GROWTH_BOUND_MB = 5.0

DBL_MAX = sys.float_info.max
DBL_MIN = sys.float_info.min
NAN, INF = math.nan, math.inf
SPECIAL = (0.0, -0.0, NAN, INF, -INF, 1e300, -1e300, DBL_MAX, -DBL_MAX, 5e-324, -5e-324,
           DBL_MIN, 1e-300, 1e30, -1e30, 1e-12)
STEP_SPECIAL = (0.0, -0.0, -1e-3, -DBL_MAX, NAN, INF, -INF, 5e-324, 1e-300, 1e300, DBL_MAX,
                1e3, 1e9)
PARAM_EDGES = (0.0, -0.0, 1.0, -1.0, 0.5, 2.0, 2.0000000000000004, 1.9999999999999998,
               0.9999999999999999, 4.0, 10.0, 13.0, 180.0, 1e-9, 1e6)
ODD = (1.0, 3.0, 5.0, 7.0, 9.0, 11.0, 13.0)
NEAR_OVERFLOW = (DBL_MAX, DBL_MAX / 2, 1e308, 1e307, 1e306, 1e300)  # finite, but t + h or
#                                                  x + h dx may overflow
BAD_VRS = (10_000, 2**31, 2**32 - 1)
N_DOF = 3  # the Table 2 arm


def _same(a, b) -> bool:
    """Bit-identical float arrays (any NaN equals any NaN)."""
    a = np.ascontiguousarray(a, dtype=np.float64).ravel()
    b = np.ascontiguousarray(b, dtype=np.float64).ravel()
    if a.shape != b.shape:
        return False
    return bool(np.all((np.isnan(a) & np.isnan(b)) | (a.view(np.uint64) == b.view(np.uint64))))


# ===========================================================================================
# the worker: runs call sequences on the real FMU (in a subprocess)


def _send(stream, obj) -> None:
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    stream.write(struct.pack("<Q", len(data)) + data)
    stream.flush()


def _recv_blocking(stream):
    head = stream.read(8)
    if len(head) < 8:
        return None
    (n,) = struct.unpack("<Q", head)
    return pickle.loads(stream.read(n))


class _Tracker:
    """The host's allocateMemory/freeMemory: libc calloc/free with bookkeeping.

    Freed blocks are quarantined (returned to libc only when the sequence is over), so no
    two blocks of one sequence share an address: a state is never confused with a later
    allocation, and a free the FMU makes with the wrong pointer shows as a bad free.
    """

    def __init__(self) -> None:
        libc = ctypes.CDLL(None)
        self._calloc = libc.calloc
        self._calloc.restype = ctypes.c_void_p
        self._calloc.argtypes = [ctypes.c_size_t, ctypes.c_size_t]
        self._free = libc.free
        self._free.argtypes = [ctypes.c_void_p]
        self._free.restype = None
        self.live: dict[int, int] = {}
        self.quarantine: list[int] = []
        self.bad_frees: list[int] = []
        self.n_alloc = 0

    def alloc(self, n, size):
        p = self._calloc(n, size)
        if p:
            self.live[p] = n * size
            self.n_alloc += 1
        return p

    def free(self, p) -> None:
        if not p:
            return
        if p not in self.live:
            self.bad_frees.append(p)  # freed twice, or never allocated by the host
            return
        del self.live[p]
        self.quarantine.append(p)

    def release(self) -> None:
        for p in self.quarantine:
            self._free(p)
        self.quarantine.clear()


_TRACKER: _Tracker | None = None
_MDS: dict[str, object] = {}


def _install_tracker() -> _Tracker:
    """Route FMUSession's memory callbacks (fmpy.calloc / fmpy.free) through a tracker."""
    global _TRACKER
    import fmpy

    if _TRACKER is None:
        _TRACKER = _Tracker()
        fmpy.calloc = _TRACKER.alloc
        fmpy.free = _TRACKER.free
    return _TRACKER


def _session(directory: str, name: str, logging_on: bool = False):
    from fmpy import read_model_description

    from fmus.session import FMUSession

    if directory not in _MDS:
        _MDS[directory] = read_model_description(directory)
    return FMUSession(directory, instance_name=name, logging_on=logging_on,
                      model_description=_MDS[directory])


def _probe(s) -> dict:
    """The instance's whole state, without side effects: get, serialize, free an FMU state."""
    from fmpy.fmi2 import fmi2FMUstate

    dll, comp = s.fmu.dll, s.fmu.component
    state = fmi2FMUstate()
    st1 = dll.fmi2GetFMUstate(comp, ctypes.byref(state))
    size = ctypes.c_size_t()
    st2 = dll.fmi2SerializedFMUstateSize(comp, state, ctypes.byref(size))
    buf = ctypes.create_string_buffer(max(size.value, 1))
    st3 = dll.fmi2SerializeFMUstate(comp, state, buf, size.value)
    st4 = dll.fmi2FreeFMUstate(comp, ctypes.byref(state))
    return {"statuses": (st1, st2, st3, st4), "blob": buf.raw[:size.value]}


def _corrupt(blob: bytes, how: str | None) -> bytes:
    b = bytearray(blob)
    if how is None:
        return bytes(b)
    if how == "magic":
        b[0] ^= 0xFF
    elif how == "guid":
        b[14] ^= 0x01
    elif how == "truncate":
        del b[-1]
    elif how == "extend":
        b += b"\0"
    elif how == "empty":
        b = bytearray()
    else:  # header fields after "FXSMCST1" | u32 len | GUID
        (glen,) = struct.unpack_from("=I", b, 8)
        off = 12 + glen
        if how == "sizes":
            (nv,) = struct.unpack_from("=I", b, off)
            struct.pack_into("=I", b, off, nv + 1)
        elif how == "mode":
            struct.pack_into("=i", b, off + 8, 3)  # not a mode (modes are 1, 2, 4, 8)
        else:
            raise ValueError(how)
    return bytes(b)


_MISC_ARRAYS = {"Integer": ctypes.c_int, "Boolean": ctypes.c_int, "String": ctypes.c_char_p}


def _call_misc(s, fn: str, arg: int):
    """The FMI functions without real variables behind them; returns (status, value)."""
    vr = (ctypes.c_uint * 1)(0)
    if fn in ("fmi2GetTypesPlatform", "fmi2GetVersion"):
        return OK, getattr(s.fmu.dll, fn)().decode()
    for kind, ctype in _MISC_ARRAYS.items():
        if fn in (f"fmi2Get{kind}", f"fmi2Set{kind}"):
            return s.status(fn, vr, arg, (ctype * 1)()), None
    if fn in ("fmi2SetRealInputDerivatives", "fmi2GetRealOutputDerivatives"):
        return s.status(fn, vr, arg, (ctypes.c_int * 1)(1), (ctypes.c_double * 1)()), None
    if fn == "fmi2GetDirectionalDerivative":
        dv = (ctypes.c_double * 1)()
        return s.status(fn, vr, arg, vr, arg, dv, dv), None
    if fn == "fmi2CancelStep":
        return s.status(fn), None
    value = {"fmi2GetStatus": ctypes.c_int, "fmi2GetRealStatus": ctypes.c_double,
             "fmi2GetIntegerStatus": ctypes.c_int, "fmi2GetBooleanStatus": ctypes.c_int,
             "fmi2GetStringStatus": ctypes.c_char_p}[fn]()
    status = s.status(fn, arg, ctypes.byref(value))
    return status, value.value


def _call_null(s, fn: str):
    """`fn` with a NULL component (through the raw function fmpy prototyped)."""
    f = getattr(s.fmu.dll, fn)
    vr = (ctypes.c_uint * 1)(0)
    val = (ctypes.c_double * 1)()
    args = {"fmi2DoStep": (0.0, 1e-3, 1), "fmi2SetReal": (vr, 1, val),
            "fmi2GetReal": (vr, 1, val), "fmi2Reset": (), "fmi2ExitInitializationMode": (),
            "fmi2GetFMUstate": (ctypes.byref(ctypes.c_void_p()),), "fmi2FreeInstance": ()}[fn]
    res = f(None, *args)
    return None if fn == "fmi2FreeInstance" else int(res)


def _bad_instantiate(s, variant: str):
    """fmi2Instantiate with a bad argument: the component (None = refused)."""
    from fmpy.fmi2 import fmi2CoSimulation, fmi2ModelExchange

    guid = s.md.guid.encode()
    cb = ctypes.byref(s.callbacks)
    args = {
        "guid": (b"x", fmi2CoSimulation, b"{00000000-0000-0000-0000-000000000000}", cb),
        "type": (b"x", fmi2ModelExchange, guid, cb),
        "empty_name": (b"", fmi2CoSimulation, guid, cb),
        "null_name": (None, fmi2CoSimulation, guid, cb),
        "null_guid": (b"x", fmi2CoSimulation, None, cb),
        "no_callbacks_bad_guid": (b"x", fmi2CoSimulation, b"{bad}", None),
    }[variant]
    name, kind, g, callbacks = args
    comp = s.fmu.dll.fmi2Instantiate(name, kind, g, b"", callbacks, 0, 0)
    if comp:
        s.fmu.dll.fmi2FreeInstance(comp)
    return bool(comp)


def _run_sequence(req: dict) -> dict:
    """Run one call sequence on a fresh instance; the per-call results and the memory."""
    from fmpy.fmi2 import fmi2FMUstate

    tracker = _install_tracker()
    tracker.bad_frees.clear()
    base_live = set(tracker.live)
    dirs = req["dirs"]
    main = _session(dirs["main"], "fuzz", req["logging_on"])
    donors: dict[str, object] = {}
    slots: list[list] = []  # [pointer, owner key, freed]
    alive = True

    def donor(key: str):
        if key not in donors:
            donors[key] = _session(dirs["main" if key == "twin" else key], f"donor-{key}")
        return donors[key]

    def execute(op):
        kind = op[0]
        s = main
        if kind in ("setup", "enter", "exit", "terminate", "reset"):
            fn = {"setup": "fmi2SetupExperiment", "enter": "fmi2EnterInitializationMode",
                  "exit": "fmi2ExitInitializationMode", "terminate": "fmi2Terminate",
                  "reset": "fmi2Reset"}[kind]
            return {"status": s.status(fn, *op[1:])}
        if kind == "set":
            pairs = op[1]
            vr = (ctypes.c_uint * max(len(pairs), 1))(*[p[0] for p in pairs])
            val = (ctypes.c_double * max(len(pairs), 1))(*[p[1] for p in pairs])
            return {"status": s.status("fmi2SetReal", vr, len(pairs), val)}
        if kind == "get":
            vrs = op[1]
            vr = (ctypes.c_uint * max(len(vrs), 1))(*vrs)
            val = (ctypes.c_double * max(len(vrs), 1))()
            st_ = s.status("fmi2GetReal", vr, len(vrs), val)
            return {"status": st_, "values": list(val)[:len(vrs)]}
        if kind == "step":
            return {"status": s.status("fmi2DoStep", *op[1:])}
        if kind in ("set_null", "get_null"):
            vr = (ctypes.c_uint * 1)(0)
            val = (ctypes.c_double * 1)()
            fn = "fmi2SetReal" if kind == "set_null" else "fmi2GetReal"
            args = (None, 1, val) if op[1] == "vr" else (vr, 1, None)
            return {"status": s.status(fn, *args)}
        if kind == "state_null":
            return {"status": s.status("fmi2GetFMUstate", None)}
        if kind == "get_state":
            k = op[1]
            ptr = fmi2FMUstate(None if k is None else slots[k][0])
            st_ = s.status("fmi2GetFMUstate", ctypes.byref(ptr))
            if k is None and st_ == OK:
                slots.append([ptr.value, "main", False])
            return {"status": st_, "same_pointer": k is None or ptr.value == slots[k][0]}
        if kind == "set_state":
            return {"status": s.status("fmi2SetFMUstate", fmi2FMUstate(slots[op[1]][0]))}
        if kind == "free_state":
            slot = slots[op[1]]
            ptr = fmi2FMUstate(slot[0])
            st_ = s.status("fmi2FreeFMUstate", ctypes.byref(ptr))
            if st_ == OK:
                slot[2] = True
            return {"status": st_, "nulled": ptr.value is None}
        if kind == "donor_state":
            d = donor(op[1])
            ptr = fmi2FMUstate()
            st_ = d.status("fmi2GetFMUstate", ctypes.byref(ptr))
            if st_ == OK:
                slots.append([ptr.value, op[1], False])
            return {"status": st_}
        if kind == "serialize":
            k, how, target = op[1:]
            src = fmi2FMUstate(slots[k][0])
            size = ctypes.c_size_t()
            st1 = s.status("fmi2SerializedFMUstateSize", src, ctypes.byref(size))
            buf = ctypes.create_string_buffer(max(size.value, 1))
            st2 = s.status("fmi2SerializeFMUstate", src, buf, size.value)
            if st2 != OK:
                return {"status": st2, "statuses": (st1, st2)}
            data = _corrupt(buf.raw[:size.value], how)
            inbuf = ctypes.create_string_buffer(data, max(len(data), 1))
            dst = fmi2FMUstate(None if target is None else slots[target][0])
            st3 = s.status("fmi2DeSerializeFMUstate", inbuf, len(data), ctypes.byref(dst))
            if st3 == OK and target is None:
                slots.append([dst.value, "main", False])
            return {"status": st3, "statuses": (st1, st2, st3)}
        if kind == "logging":
            on, cats = op[1:]
            if cats is None:
                return {"status": s.status("fmi2SetDebugLogging", on, 0, None)}
            arr = (ctypes.c_char_p * len(cats))(*[None if c is None else c.encode()
                                                  for c in cats])
            return {"status": s.status("fmi2SetDebugLogging", on, len(cats), arr)}
        if kind == "misc":
            st_, value = _call_misc(s, op[1], op[2])
            return {"status": st_, "value": value}
        if kind == "null":
            return {"status": _call_null(s, op[1])}
        if kind == "bad_instantiate":
            return {"status": None, "component": _bad_instantiate(s, op[1])}
        if kind == "free_instance":
            s.close()
            return {"status": None}
        raise ValueError(f"unknown op {kind}")

    results = []
    initial = _probe(main)
    for op in req["ops"]:
        n0 = len(main.messages)
        try:
            res = execute(op)
        except Exception as exc:  # a harness problem, reported as such
            res = {"status": None, "exception": repr(exc)}
        if op[0] == "free_instance":
            alive = False
        res["messages"] = [m for m in main.messages[n0:] if m[1] != "logCalls"]
        if alive:
            n1 = len(main.messages)
            res["probe"] = _probe(main)
            res["probe_messages"] = [m for m in main.messages[n1:] if m[1] != "logCalls"]
        results.append(res)
        if "exception" in res or not alive:
            break

    # the states left: each freed by the instance that made it; fmi2FreeInstance freed
    # main's ("all the allocated memory", FMI 2.0), so they are not passed again
    for slot in slots:
        p, owner, freed = slot
        if freed or (owner == "main" and not alive):
            continue
        sess = main if owner == "main" else donor(owner)
        ptr = fmi2FMUstate(p)
        sess.status("fmi2FreeFMUstate", ctypes.byref(ptr))
        slot[2] = True
    if alive:
        main.close()
    for d in donors.values():
        d.close()
    leaked = {p: n for p, n in tracker.live.items() if p not in base_live}
    bad_frees = list(tracker.bad_frees)
    n_alloc = tracker.n_alloc
    tracker.release()
    return {"initial": initial, "results": results, "leaked": leaked, "bad_frees": bad_frees,
            "n_alloc": n_alloc}


def _rss_bytes() -> int:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def _memory_cycles(req: dict) -> dict:
    """Instantiate/free cycles: RSS after each mark, FMU allocations left after each cycle."""
    import gc

    from fmpy.fmi2 import fmi2CoSimulation, fmi2FMUstate

    tracker = _install_tracker()
    out: dict[str, dict] = {}
    rows = req["rows"]
    marks = req["marks"]
    for label, directory in req["dirs"].items():
        # (a) the full life cycle through fmpy: load, instantiate, initialise, step, FMU
        # state (get, serialize, deserialize, free), terminate, reset, free, unload
        rss, max_live = [], 0
        for k in range(1, marks[-1] + 1):
            s = _session(directory, f"cycle{k}")
            vin = [v.valueReference for v in s.md.modelVariables if v.causality == "input"]
            vout = [v.valueReference for v in s.md.modelVariables if v.causality == "output"]
            s.fmu.setupExperiment(startTime=0.0)
            s.fmu.enterInitializationMode()
            s.fmu.setReal(vin, rows[0])
            s.fmu.exitInitializationMode()
            for j in range(5):
                s.fmu.setReal(vin, rows[1 + j])
                s.fmu.getReal(vout)
                s.fmu.doStep(j * 1e-3, 1e-3)
            state = s.fmu.getFMUstate()
            copy = s.fmu.deSerializeFMUstate(s.fmu.serializeFMUstate(state))
            s.fmu.setFMUstate(copy)
            s.fmu.freeFMUstate(state)
            s.fmu.freeFMUstate(copy)
            s.fmu.terminate()
            s.fmu.reset()
            max_live = max(max_live, len(tracker.live))
            s.close()
            if tracker.live or tracker.bad_frees:
                break
            tracker.release()
            if k in marks:
                gc.collect()
                rss.append(_rss_bytes())
        out[f"{label} session"] = {"rss": rss, "cycles": k, "live_after": len(tracker.live),
                                   "bad_frees": len(tracker.bad_frees),
                                   "max_live_in_cycle": max_live}
        # (b) fmi2Instantiate/fmi2FreeInstance on one loaded library
        host = _session(directory, "host")
        dll, guid = host.fmu.dll, host.md.guid.encode()
        cb = ctypes.byref(host.callbacks)
        vr = (ctypes.c_uint * len(rows[0]))(*range(len(rows[0])))
        rss = []
        for k in range(1, marks[-1] + 1):
            comp = dll.fmi2Instantiate(f"raw{k}".encode(), fmi2CoSimulation, guid, b"", cb,
                                       0, 0)
            dll.fmi2SetupExperiment(comp, 0, 0.0, 0.0, 0, 0.0)
            dll.fmi2EnterInitializationMode(comp)
            dll.fmi2SetReal(comp, vr, len(rows[0]), (ctypes.c_double * len(rows[0]))(*rows[0]))
            dll.fmi2ExitInitializationMode(comp)
            dll.fmi2DoStep(comp, 0.0, 1e-3, 1)
            state = fmi2FMUstate()
            dll.fmi2GetFMUstate(comp, ctypes.byref(state))
            dll.fmi2FreeFMUstate(comp, ctypes.byref(state))
            dll.fmi2FreeInstance(comp)
            if len(tracker.live) > 2:  # the host instance's own two blocks
                break
            tracker.release()
            if k in marks:
                gc.collect()
                rss.append(_rss_bytes())
        out[f"{label} instance"] = {"rss": rss, "cycles": k,
                                    "live_after": len(tracker.live) - 2,
                                    "bad_frees": len(tracker.bad_frees)}
        host.close()
        tracker.release()
    return out


def _worker_main() -> None:
    import faulthandler

    faulthandler.enable()  # a crash prints the Python stack (the FMI call) to stderr
    out = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)  # anything else printed goes to stderr, not into the protocol
    inp = sys.stdin.buffer
    while True:
        req = _recv_blocking(inp)
        if req is None:
            return
        handler = {"run": _run_sequence, "memory": _memory_cycles}[req["cmd"]]
        _send(out, handler(req))


class WorkerDied(AssertionError):
    pass


class Worker:
    """The parent's end of the worker subprocess; restarted after a crash."""

    def __init__(self, log_dir: Path) -> None:
        self.log_dir = log_dir
        self.proc: subprocess.Popen | None = None
        self.starts = 0

    def _start(self) -> None:
        self.starts += 1
        self.err_path = self.log_dir / f"worker-{self.starts}.stderr"
        self._err = open(self.err_path, "wb")
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(
            [str(ROOT)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]))
        self.proc = subprocess.Popen([sys.executable, "-m", "tests.test_fmu_fuzz", "--worker"],
                                     cwd=ROOT, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=self._err, env=env)

    def _read(self, n: int, deadline: float) -> bytes:
        fd = self.proc.stdout.fileno()
        chunks, got = [], 0
        while got < n:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([fd], [], [], left)[0]:
                raise TimeoutError(f"no answer within {SEQUENCE_TIMEOUT_S} s")
            chunk = os.read(fd, n - got)
            if not chunk:
                raise EOFError("the worker closed its output")
            chunks.append(chunk)
            got += len(chunk)
        return b"".join(chunks)

    def request(self, req: dict, timeout: float = SEQUENCE_TIMEOUT_S):
        if self.proc is None or self.proc.poll() is not None:
            self._start()
        deadline = time.monotonic() + timeout
        try:
            _send(self.proc.stdin, req)
            (n,) = struct.unpack("<Q", self._read(8, deadline))
            return pickle.loads(self._read(n, deadline))
        except (BrokenPipeError, EOFError, TimeoutError) as exc:
            if self.proc.poll() is None:
                self.proc.kill()
            rc = self.proc.wait()
            self._err.close()
            self.proc = None
            tail = self.err_path.read_text(errors="replace")[-3000:]
            how = (f"killed by signal {-rc}" if rc < 0 else f"exit status {rc}")
            raise WorkerDied(f"the FMU worker process died ({how}; {exc}); "
                             f"FXSMC_FUZZ_SEED={FUZZ_SEED}\n--- worker stderr ---\n{tail}"
                             ) from None

    def close(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            try:
                self.proc.stdin.close()
                self.proc.wait(timeout=30)
            except (OSError, subprocess.TimeoutExpired):
                self.proc.kill()
                self.proc.wait()
            self._err.close()
        self.proc = None


# ===========================================================================================
# the model: what the FMU must do (fmus/README.md), with the law evaluated by CasADi


@dataclasses.dataclass(frozen=True)
class Layout:
    law: str
    guid: str
    names: tuple[str, ...]
    start: tuple[float, ...]
    nu: int
    ny: int
    npar: int
    nx: int

    @property
    def nv(self) -> int:
        return self.nu + self.ny + self.npar

    @property
    def vr_y(self) -> int:
        return self.nu

    @property
    def vr_p(self) -> int:
        return self.nu + self.ny


def layout_of(directory: str, law: str) -> Layout:
    from fmpy import read_model_description

    md = read_model_description(directory)
    var = sorted(md.modelVariables, key=lambda v: v.valueReference)
    assert [v.valueReference for v in var] == list(range(len(var)))
    count = {c: sum(v.causality == c for v in var) for c in ("input", "output", "parameter")}
    return Layout(law, md.guid, tuple(v.name for v in var),
                  tuple(float(v.start) if v.start is not None else 0.0 for v in var),
                  count["input"], count["output"], count["parameter"], _functions(law).nx)


@cache
def _functions(law: str):
    return support.functions(law)


def expected_violations(law: str, theta) -> tuple[list[str], list[str]]:
    """Python's (errors, warnings) for a parameter vector, as the FMU must log them."""
    from controllers import PARAM_CLASSES
    from controllers.params import violations

    cls = PARAM_CLASSES[law]
    n = N_DOF
    values, i = {}, 0
    for f in dataclasses.fields(cls):
        if f.name in cls.per_joint:
            values[f.name] = tuple(float(x) for x in theta[i:i + n])
            i += n
        else:
            values[f.name] = float(theta[i])
            i += 1
    bad = [f"{law}.{name} must be finite, got {x}" for name, v in values.items()
           for x in (v if isinstance(v, tuple) else (v,)) if not math.isfinite(x)]
    if bad:  # as Python's _number: a non-finite value stops the check before the rules
        return bad, []
    p = object.__new__(cls)
    for name, v in values.items():
        object.__setattr__(p, name, v)
    try:
        return violations(p)
    except (OverflowError, ZeroDivisionError):
        # Python's float arithmetic raises where C's gives inf: eq28_holds with lam or
        # kappa1 beyond ~1e154 (lam**2 overflows) or kappa1 below ~1e-162 (kappa1**2 is 0):
        # judge Eq. 28 in IEEE arithmetic, as the FMU does
        from unittest import mock

        import controllers.rules as rules_module

        with mock.patch.object(rules_module, "eq28_holds", _eq28_holds_ieee):
            return violations(p)


def _eq28_holds_ieee(kappa1: float, kappa2: float, lam: float) -> bool:
    """controllers.params.eq28_holds with C's arithmetic (fxsmc_rules.h, fx_eq28_holds)."""
    k1, k2, lam = np.float64(kappa1), np.float64(kappa2), np.float64(lam)
    with np.errstate(all="ignore"):
        if k1 <= 0.0:
            return False
        if k1 <= 2.0 * np.sqrt(lam):
            return bool(k2 > k1 ** 2 / 4.0 + 4.0 * lam ** 2 / k1 ** 2)
        return bool(k2 > 2.0 * lam)


@dataclasses.dataclass
class Snap:
    """The FMU's fx_data: what an FMU state holds (and what the probe reads)."""

    mode: int
    x_valid: int
    time: float
    h_last: float
    vars: np.ndarray
    x: np.ndarray

    def copy(self) -> Snap:
        return dataclasses.replace(self, vars=self.vars.copy(), x=self.x.copy())


def decode_state(blob: bytes, lay: Layout) -> Snap:
    """The serialized layout of fxsmc_fmi2.c (native byte order)."""
    assert blob[:8] == b"FXSMCST1", blob[:8]
    (glen,) = struct.unpack_from("=I", blob, 8)
    assert blob[12:12 + glen].decode() == lay.guid
    off = 12 + glen
    nv, nx, mode, x_valid = struct.unpack_from("=IIii", blob, off)
    assert (nv, nx) == (lay.nv, lay.nx)
    t, h = struct.unpack_from("=dd", blob, off + 16)
    off += 32
    v = np.frombuffer(blob, dtype="=f8", count=nv, offset=off).copy()
    x = np.frombuffer(blob, dtype="=f8", count=nx, offset=off + 8 * nv).copy()
    assert off + 8 * (nv + nx) == len(blob)
    return Snap(mode, x_valid, t, h, v, x)


class Expect(dict):
    """What one call must do: status (a set), values, logged messages, the state after."""


class Model:
    def __init__(self, lay: Layout, logging_on: bool) -> None:
        self.lay = lay
        self.f = _functions(lay.law)
        self.d = self.defaults()
        self.log_calls = logging_on
        self.log_warnings = True
        self.alive = True
        self.slots: list[dict] = []  # {"kind": main|twin|other_law|other_guid, "freed", "data"}
        # freed: by fmi2FreeFMUstate or with the instance; a freed slot is never drawn again
        self.times = [0.0]
        self.last: tuple = ()

    def defaults(self) -> Snap:
        lay = self.lay
        return Snap(INSTANTIATED, 0, 0.0, 1e-3, np.array(lay.start, dtype=float),
                    np.zeros(lay.nx))

    # -- the law ------------------------------------------------------------------------
    def _init(self, u, p) -> np.ndarray:
        n = self.lay.nu // 5
        return np.asarray(self.f.init(u[:n], u[n:2 * n], p), dtype=float).ravel()

    def _evaluate(self, h: float, fn: str = "fmi2DoStep") -> int:
        """fx_evaluate: the outputs at (x, u, theta); on success x_next is kept.

        Before fmi2ExitInitializationMode the parameters are checked first (errors only:
        the warnings come at the exit); `self.validation` says what is logged then.
        """
        lay, d = self.lay, self.d
        u, p = d.vars[:lay.nu], d.vars[lay.vr_p:]
        self.validation = None
        if not np.all(np.isfinite(u)):
            return ERROR
        if not d.x_valid:
            errs, _ = expected_violations(lay.law, p)
            if errs:
                self.validation = (fn, errs, [])
                return ERROR
        x = d.x if d.x_valid else self._init(u, p)
        n = lay.nu // 5
        r = self.f.step(x, *[u[k * n:(k + 1) * n] for k in range(5)], d.time, h, p)
        x_next = np.asarray(r[0], dtype=float).ravel()
        y = np.concatenate([np.asarray(a, dtype=float).ravel() for a in r[1:]])
        if not (np.all(np.isfinite(y)) and np.all(np.isfinite(x_next[:lay.nx]))):
            return ERROR
        d.vars[lay.vr_y:lay.vr_p] = y
        self.x_next = x_next
        return OK

    # -- calls --------------------------------------------------------------------------
    def apply(self, op) -> Expect:
        e = getattr(self, "op_" + op[0])(*op[1:])
        self.last = (op[0], frozenset(e["status"]))
        e.setdefault("logged", e["status"] in ({ERROR}, {DISCARD}))
        if self.alive:
            e["snap"] = self.d.copy()
        e["log_warnings"] = self.log_warnings
        return e

    def _in(self, allowed: int) -> bool:
        return bool(self.d.mode & allowed)

    @staticmethod
    def _err(**kw) -> Expect:
        return Expect(status={ERROR}, **kw)

    def op_setup(self, tol_defined, tol, start, stop_defined, stop):
        if not self._in(INSTANTIATED) or not math.isfinite(start):
            return self._err()
        self.d.time = start
        self.times.append(start)
        return Expect(status={OK})

    def op_enter(self):
        if not self._in(INSTANTIATED):
            return self._err()
        self.d.mode = INIT
        return Expect(status={OK})

    def op_exit(self):
        fn = "fmi2ExitInitializationMode"
        if not self._in(INIT):
            return self._err()
        lay, d = self.lay, self.d
        errs, warns = expected_violations(lay.law, d.vars[lay.vr_p:])
        validation = (fn, errs, warns)
        if errs:
            return self._err(validation=validation)
        u = d.vars[:lay.nu]
        if not np.all(np.isfinite(u)):
            return self._err(validation=validation)
        x0 = self._init(u, d.vars[lay.vr_p:])
        if not np.all(np.isfinite(x0[:lay.nx])):
            return self._err(validation=validation)
        d.x = x0[:lay.nx].copy()
        d.x_valid = 1
        d.mode = STEP
        return Expect(status={WARNING if warns else OK}, validation=validation)

    def op_terminate(self):
        if not self._in(STEP):
            return self._err()
        self.d.mode = TERMINATED
        return Expect(status={OK})

    def op_reset(self):
        self.d = self.defaults()
        self.times.append(0.0)
        return Expect(status={OK})

    def op_set(self, pairs):
        fn = "fmi2SetReal"
        lay, d = self.lay, self.d
        if not self._in(INSTANTIATED | INIT | STEP):
            return self._err()
        if any(vr >= lay.nv for vr, _ in pairs):
            return self._err()
        if any(lay.vr_y <= vr < lay.vr_p for vr, _ in pairs):
            return self._err()
        status, validation = OK, None
        if d.mode == STEP and any(vr >= lay.vr_p for vr, _ in pairs):
            theta = d.vars[lay.vr_p:].copy()
            for vr, v in pairs:
                if vr >= lay.vr_p:
                    theta[vr - lay.vr_p] = v
            errs, warns = expected_violations(lay.law, theta)
            validation = (fn, errs, warns)
            if errs:
                return self._err(validation=validation)
            status = WARNING if warns else OK
        for vr, v in pairs:
            d.vars[vr] = v
        return Expect(status={status}, validation=validation)

    def op_get(self, vrs):
        lay, d = self.lay, self.d
        if not self._in(INIT | STEP | TERMINATED) or any(vr >= lay.nv for vr in vrs):
            return self._err()
        status, validation = OK, None
        if any(lay.vr_y <= vr < lay.vr_p for vr in vrs):
            status = self._evaluate(d.h_last, "fmi2GetReal")
            validation = self.validation
        return Expect(status={status}, values=[d.vars[vr] for vr in vrs],
                      validation=validation)

    def op_step(self, t, h, no_set_prior):
        d = self.d
        if not self._in(STEP) or not (h > 0.0 and math.isfinite(h)):
            return self._err()
        tol = 1e-9 * max(abs(d.time), 1.0)
        if not (math.isfinite(t) and math.isfinite(d.time) and abs(t - d.time) <= tol):
            return self._err()  # currentCommunicationPoint: the previous point plus its step
        if not math.isfinite(t + h):
            return self._err()  # the next communication point would not be a number
        if self._evaluate(h) != OK:
            return self._err()
        d.x = self.x_next[:self.lay.nx].copy()
        d.time = t + h
        d.h_last = h
        self.times.append(d.time)
        return Expect(status={OK})

    def op_set_null(self, which):
        return self._err()

    def op_get_null(self, which):
        return self._err()

    def op_state_null(self):
        return self._err()

    def _own(self, k) -> bool:
        """A state this instance made (a twin's, of the same FMU, is another instance's)."""
        s = self.slots[k]
        assert not s["freed"], "the strategies never draw a freed state"
        return s["kind"] == "main"

    def op_get_state(self, k):
        if k is None:
            self.slots.append({"kind": "main", "freed": False, "data": self.d.copy()})
            return Expect(status={OK})
        if not self._own(k):
            return self._err()  # another instance's state
        self.slots[k]["data"] = self.d.copy()
        return Expect(status={OK}, same_pointer=True)

    def op_set_state(self, k):
        if not self._own(k):
            return self._err()
        self.d = self.slots[k]["data"].copy()
        return Expect(status={OK})

    def op_free_state(self, k):
        if not self._own(k):
            return self._err()
        self.slots[k]["freed"] = True
        return Expect(status={OK}, nulled=True)

    def op_donor_state(self, key):
        # another instance's state (of this FMU or another): refused here, whatever its FMU
        self.slots.append({"kind": key, "freed": False, "data": None})
        return Expect(status={OK}, logged=False)

    def op_serialize(self, k, how, target):
        if not self._own(k):
            return self._err(statuses=(ERROR, ERROR))  # its size is refused too
        if how is not None or (target is not None and not self._own(target)):
            return self._err(statuses=(OK, OK, ERROR))
        data = self.slots[k]["data"].copy()
        if target is None:
            self.slots.append({"kind": "main", "freed": False, "data": data})
        else:
            self.slots[target]["data"] = data
        return Expect(status={OK}, statuses=(OK, OK, OK))

    def op_logging(self, on, cats):
        if cats is None:  # FMI 2.0: nCategories = 0 means every category
            self.log_calls = self.log_warnings = bool(on)
            return Expect(status={OK})
        calls, warnings_ = self.log_calls, self.log_warnings
        for c in cats:
            if c == "logCalls":
                calls = bool(on)
            elif c == "logStatusWarning":
                warnings_ = bool(on)
            elif c not in ("logStatusError", "logStatusDiscard"):  # these are always on
                return self._err()
        self.log_calls, self.log_warnings = calls, warnings_
        return Expect(status={OK})

    _VAR_FNS = {f"fmi2Get{k}": INIT | STEP | TERMINATED for k in _MISC_ARRAYS} | {
        f"fmi2Set{k}": INSTANTIATED | INIT | STEP for k in _MISC_ARRAYS} | {
        "fmi2SetRealInputDerivatives": INSTANTIATED | INIT | STEP,
        "fmi2GetRealOutputDerivatives": STEP | TERMINATED}

    def op_misc(self, fn, arg):
        if fn == "fmi2GetTypesPlatform":
            return Expect(status={OK}, value="default", logged=False)
        if fn == "fmi2GetVersion":
            return Expect(status={OK}, value="2.0", logged=False)
        if fn in self._VAR_FNS:
            if not self._in(self._VAR_FNS[fn]) or arg:
                return self._err()
            return Expect(status={OK})
        if fn == "fmi2GetDirectionalDerivative":
            return self._err()  # providesDirectionalDerivative = false
        if fn == "fmi2CancelStep":
            return self._err()  # no asynchronous step to cancel
        if not self._in(STEP | TERMINATED):
            return self._err()
        if fn == "fmi2GetRealStatus" and arg == LAST_SUCCESSFUL_TIME:
            return Expect(status={OK}, value=self.d.time)
        if fn == "fmi2GetBooleanStatus" and arg == TERMINATED_KIND:
            return Expect(status={OK}, value=0)
        return Expect(status={DISCARD})

    def op_null(self, fn):
        # no instance, so nothing to log to; fmi2FreeInstance(NULL) is ignored
        return Expect(status={None} if fn == "fmi2FreeInstance" else {ERROR}, logged=False)

    def op_bad_instantiate(self, variant):
        return Expect(status={None}, component=False,
                      logged=variant != "no_callbacks_bad_guid")

    def op_free_instance(self):
        self.alive = False
        for s in self.slots:  # fmi2FreeInstance frees the instance's states
            if s["kind"] == "main":
                s["freed"] = True
        return Expect(status={None}, logged=False)


# ===========================================================================================
# the comparison


def _describe(lay: Layout, snap: Snap) -> str:
    v = ", ".join(f"{n}={x!r}" for n, x in zip(lay.names, snap.vars, strict=True))
    return (f"mode={MODE_NAMES.get(snap.mode, snap.mode)} x_valid={snap.x_valid} "
            f"time={snap.time!r} h_last={snap.h_last!r} x={list(snap.x)} {v}")


def check_call(lay: Layout, i: int, op, e: Expect, r: dict) -> list[str]:
    """Every way call `i` differs from the model (empty: it behaved)."""
    bad = []
    if "exception" in r:
        return [f"the harness raised {r['exception']}"]
    status = r["status"]
    if status in (FATAL, PENDING):
        bad.append(f"returned fmi2Fatal/fmi2Pending ({status})")
    if status not in e["status"]:
        bad.append(f"status {status}, expected one of {sorted(e['status'], key=str)}")
    for key in ("statuses", "same_pointer", "nulled", "component"):
        if key in e and r.get(key) != e[key]:
            bad.append(f"{key} = {r.get(key)!r}, expected {e[key]!r}")
    if "value" in e and r.get("value") != e["value"] and not (
            isinstance(e["value"], float) and _same(r.get("value"), e["value"])):
        bad.append(f"value {r.get('value')!r}, expected {e['value']!r}")
    if "values" in e and status in (OK, WARNING, ERROR):
        if not _same(r["values"], e["values"]):
            bad.append(f"values {r['values']}, expected {e['values']}")
        out = [x for vr, x in zip(op[1], r["values"], strict=True) if lay.vr_y <= vr < lay.vr_p]
        if not all(math.isfinite(x) for x in out):
            bad.append(f"non-finite output read: {out}")
    msgs = r["messages"]
    errors = [m for st_, _, m in msgs if st_ >= ERROR]
    warns = [m for st_, _, m in msgs if st_ == WARNING]
    refusals = [(st_, m) for st_, _, m in msgs if st_ >= DISCARD]
    if e["logged"] and not refusals:
        bad.append("refused without logging why")
    if status == DISCARD and any(st_ != DISCARD for st_, _ in refusals):
        bad.append(f"fmi2Discard, but logged with another status: {refusals}")
    if status == OK and op[0] not in ("bad_instantiate",) and (refusals or warns):
        bad.append(f"fmi2OK, but logged {refusals + warns}")
    if "validation" in e and e["validation"] is not None:
        fn, py_errs, py_warns = e["validation"]
        exp_w = [f"{fn}: {w}" for w in py_warns] if e["log_warnings"] else []
        if len(warns) != len(exp_w) or not all(
                m.startswith(w) for m, w in zip(warns, exp_w, strict=False)):
            bad.append(f"warnings {warns}, expected Python's {exp_w}")
        if py_errs:
            exp_e = [f"{fn}: {m}" for m in py_errs]
            if len(errors) != len(exp_e) + 1 or not all(
                    m.startswith(x) for m, x in zip(errors, exp_e, strict=False)):
                bad.append(f"errors {errors}, expected Python's {exp_e} and a summary")
    if "snap" in e:
        p = r.get("probe")
        if p is None:
            bad.append("no state read after the call")
        elif p["statuses"] != (OK, OK, OK, OK) or r["probe_messages"]:
            bad.append(f"reading the state: {p['statuses']} {r['probe_messages']}")
        else:
            got, want = decode_state(p["blob"], lay), e["snap"]
            y = got.vars[lay.vr_y:lay.vr_p]
            if not np.all(np.isfinite(y)):
                bad.append(f"non-finite outputs in the state: {list(y)}")
            if not np.all(np.isfinite(got.x)):
                bad.append(f"non-finite observer state: {list(got.x)}")
            same = (got.mode == want.mode and got.x_valid == want.x_valid
                    and _same(got.time, want.time) and _same(got.h_last, want.h_last)
                    and _same(got.vars, want.vars) and _same(got.x, want.x))
            if not same:
                diff = [n for n, a, b in zip(lay.names, got.vars, want.vars, strict=True)
                        if not _same(a, b)]
                bad.append(f"state after the call differs (variables {diff}):\n"
                           f"      FMU:   {_describe(lay, got)}\n"
                           f"      model: {_describe(lay, want)}")
    return bad


# ===========================================================================================
# the strategies: call sequences biased towards the legal path, with every kind of misuse


def weighted(*pairs):
    return st.sampled_from([s for w, s in pairs for _ in range(w)]).flatmap(lambda s: s)


def any_value():
    return weighted((6, st.floats(-3.0, 3.0)), (3, st.sampled_from(SPECIAL)),
                    (1, st.floats(allow_nan=True, allow_infinity=True)))


def param_value(lay: Layout, vr: int):
    start = lay.start[vr]
    name = lay.names[vr].partition("[")[0]
    pairs = [(5, st.just(start)), (3, st.floats(0.5, 1.5).map(lambda f: start * f)),
             (2, st.sampled_from(PARAM_EDGES)), (1, st.sampled_from(SPECIAL)),
             (1, st.floats(-10.0, 400.0))]
    if name in ("q_exp", "eta"):
        pairs.append((6, st.sampled_from(ODD)))
    return weighted(*pairs)


@cache
def _rows() -> np.ndarray:
    return np.vstack([support.input_sequence(3, 60, seed=k) for k in range(3)])


def st_set_row(m: Model):
    lay = m.lay

    def build(args):
        k, repl = args
        row = [float(x) for x in _rows()[k]]
        for j, v in repl:
            row[j] = v
        return ("set", list(enumerate(row)))

    repl = st.lists(st.tuples(st.integers(0, lay.nu - 1), st.sampled_from(SPECIAL)),
                    max_size=2)
    return st.tuples(st.integers(0, len(_rows()) - 1),
                     weighted((3, st.just([])), (1, repl))).map(build)


def st_set_inputs(m: Model):
    return st.lists(st.tuples(st.integers(0, m.lay.nu - 1), any_value()), min_size=1,
                    max_size=5).map(lambda p: ("set", p))


def st_set_params(m: Model):
    lay = m.lay
    vr = st.integers(lay.vr_p, lay.nv - 1)
    pair = vr.flatmap(lambda v: st.tuples(st.just(v), param_value(lay, v)))
    return st.lists(pair, min_size=1, max_size=4).map(lambda p: ("set", p))


def st_set_params_start(m: Model):
    lay = m.lay
    return st.just(("set", [(vr, lay.start[vr]) for vr in range(lay.vr_p, lay.nv)]))


def st_set_mixed(m: Model):
    vr = weighted((4, st.integers(0, m.lay.nv - 1)), (1, st.sampled_from(BAD_VRS)),
                  (1, st.sampled_from((m.lay.nv, m.lay.nv + 1))))
    return st.lists(st.tuples(vr, any_value()), min_size=0, max_size=4).map(
        lambda p: ("set", p))


def st_get_outputs(m: Model):
    return st.just(("get", list(range(m.lay.vr_y, m.lay.vr_p))))


def st_get_random(m: Model):
    vr = weighted((6, st.integers(0, m.lay.nv - 1)), (1, st.sampled_from(BAD_VRS + (m.lay.nv,))))
    return st.lists(vr, max_size=6).map(lambda v: ("get", v))


def st_step(m: Model):
    d = m.d
    near = d.time + 0.4e-9 * max(abs(d.time), 1.0) if math.isfinite(d.time) else d.time
    t = weighted((10, st.just(d.time)), (1, st.just(near)), (2, st.sampled_from(m.times)),
                 (1, st.floats(allow_nan=True, allow_infinity=True)),
                 (1, st.sampled_from(SPECIAL)), (1, st.just(d.time + d.h_last)))
    h = weighted((8, st.just(d.h_last)), (2, st.just(1e-3)), (2, st.floats(1e-6, 0.1)),
                 (2, st.sampled_from(STEP_SPECIAL)),
                 (1, st.floats(allow_nan=True, allow_infinity=True)),
                 (2 if abs(d.time) < 1e300 else 8, st.sampled_from(NEAR_OVERFLOW)))
    return st.tuples(st.just("step"), t, h, st.sampled_from((0, 1)))


def st_cycle(m: Model):
    """A master's step: set the inputs, get the outputs, fmi2DoStep (three calls)."""
    return st.tuples(st_set_row(m), st_get_outputs(m), st_step(m)).map(list)


def st_setup(m: Model):
    start = weighted((6, st.just(0.0)), (2, st.floats(-1e3, 1e3)), (1, st.sampled_from(SPECIAL)),
                     (1, st.sampled_from(NEAR_OVERFLOW)))
    return st.tuples(st.just("setup"), st.sampled_from((0, 1)), st.sampled_from((1e-6, NAN)),
                     start, st.sampled_from((0, 1)), st.sampled_from((20.0, -1.0, NAN)))


def _live(m: Model) -> list[int]:
    """The slots that may be passed: never a freed state (undefined behaviour for any FMU)."""
    return [k for k, s in enumerate(m.slots) if not s["freed"]]


def _slot(m: Model):
    live = _live(m)
    return st.sampled_from(live) if live else st.none()


def st_get_state(m: Model):
    k = weighted((2, st.none()), (2, _slot(m))) if _live(m) else st.none()
    return k.map(lambda k: ("get_state", k))


def st_slot_op(kind: str):
    def build(m: Model):
        if not _live(m):
            return st.just(("get_state", None))
        return _slot(m).map(lambda k: (kind, k))
    return build


def st_serialize(m: Model):
    if not _live(m):
        return st.just(("get_state", None))
    how = st.sampled_from((None, None, None, "magic", "guid", "truncate", "extend", "empty",
                           "sizes", "mode"))
    target = weighted((3, st.none()), (1, _slot(m)))
    return st.tuples(st.just("serialize"), _slot(m), how, target)


def st_donor_state(m: Model):
    return st.sampled_from(("twin", "other_law", "other_guid")).map(
        lambda k: ("donor_state", k))


def st_logging(m: Model):
    cat = st.sampled_from(("logCalls", "logStatusWarning", "logStatusError", "logStatusDiscard",
                           "logBogus", None))
    cats = weighted((1, st.none()), (3, st.lists(cat, min_size=1, max_size=3)))
    return st.tuples(st.just("logging"), st.sampled_from((0, 1)), cats)


MISC_FNS = ("fmi2GetInteger", "fmi2GetBoolean", "fmi2GetString", "fmi2SetInteger",
            "fmi2SetBoolean", "fmi2SetString", "fmi2SetRealInputDerivatives",
            "fmi2GetRealOutputDerivatives", "fmi2GetDirectionalDerivative", "fmi2CancelStep",
            "fmi2GetStatus", "fmi2GetRealStatus", "fmi2GetIntegerStatus",
            "fmi2GetBooleanStatus", "fmi2GetStringStatus", "fmi2GetTypesPlatform",
            "fmi2GetVersion")


def st_misc(m: Model):
    return st.tuples(st.just("misc"), st.sampled_from(MISC_FNS), st.integers(0, 3))


def st_null(m: Model):
    return st.sampled_from(("fmi2DoStep", "fmi2SetReal", "fmi2GetReal", "fmi2Reset",
                            "fmi2ExitInitializationMode", "fmi2GetFMUstate",
                            "fmi2FreeInstance")).map(lambda f: ("null", f))


def st_bad_instantiate(m: Model):
    return st.sampled_from(("guid", "type", "empty_name", "null_name", "null_guid",
                            "no_callbacks_bad_guid")).map(lambda v: ("bad_instantiate", v))


def _const(op):
    return lambda m: st.just(op)


BUILDERS = {
    "setup": st_setup, "enter": _const(("enter",)), "exit": _const(("exit",)),
    "terminate": _const(("terminate",)), "reset": _const(("reset",)),
    "set_row": st_set_row, "set_inputs": st_set_inputs, "set_params": st_set_params,
    "set_params_start": st_set_params_start, "set_mixed": st_set_mixed,
    "get_outputs": st_get_outputs, "get_random": st_get_random, "step": st_step,
    "cycle": st_cycle,
    "set_null": lambda m: st.sampled_from((("set_null", "vr"), ("set_null", "value"))),
    "get_null": lambda m: st.sampled_from((("get_null", "vr"), ("get_null", "value"))),
    "state_null": _const(("state_null",)),
    "get_state": st_get_state, "set_state": st_slot_op("set_state"),
    "free_state": st_slot_op("free_state"), "serialize": st_serialize,
    "donor_state": st_donor_state, "logging": st_logging, "misc": st_misc, "null": st_null,
    "bad_instantiate": st_bad_instantiate, "free_instance": _const(("free_instance",)),
}
# any call at any time, rarely; the legal path of the current mode, mostly
CHAOS = {k: 1 for k in BUILDERS} | {"free_instance": 1, "get_outputs": 2, "step": 2,
                                    "get_state": 2, "set_state": 2}
BY_MODE = {
    INSTANTIATED: {"setup": 2, "set_params": 2, "set_row": 2, "enter": 8},
    INIT: {"set_row": 6, "set_params": 2, "set_params_start": 2, "get_outputs": 3, "exit": 8,
           "get_state": 1},
    STEP: {"cycle": 10, "set_row": 4, "get_outputs": 4, "step": 8, "set_params": 3, "set_inputs": 3,
           "set_params_start": 1, "get_state": 2, "set_state": 2, "free_state": 1,
           "serialize": 1, "donor_state": 1, "misc": 1, "get_random": 1, "terminate": 1},
    TERMINATED: {"get_outputs": 2, "reset": 4, "get_state": 1, "set_state": 2,
                 "donor_state": 1, "misc": 1},
}


def st_op(m: Model):
    weights = dict(CHAOS)
    for k, w in BY_MODE.get(m.d.mode, {}).items():
        weights[k] += 6 * w
    if m.last == ("step", frozenset({ERROR})):
        weights["step"] += 100  # a master retries a refused step (with the usual step size)
    kinds = [k for k, w in weights.items() for _ in range(w)]
    return st.sampled_from(kinds).flatmap(lambda k: BUILDERS[k](m))


# ===========================================================================================
# the tests


@pytest.fixture(scope="session")
def fuzz_env(tmp_path_factory):
    """The FMUs (built once per session, shared with the other FMU tests), extracted once."""
    from fmpy import extract

    dirs: dict[tuple[str, str], str] = {}
    for law in support.LAWS:
        for pset in support.PSETS:
            path = support.fmu_path(tmp_path_factory, law, pset)
            dirs[law, pset] = extract(str(path),
                                      unzipdir=str(tmp_path_factory.mktemp(f"fuzz-{law}-{pset}")))
    layouts = {key: layout_of(d, key[0]) for key, d in dirs.items()}
    worker = Worker(tmp_path_factory.mktemp("fuzz-worker"))
    yield {"dirs": dirs, "layouts": layouts, "worker": worker}
    worker.close()


def _law_dirs(env, law: str) -> dict[str, str]:
    other = support.LAWS[(support.LAWS.index(law) + 1) % len(support.LAWS)]
    return {"main": env["dirs"][law, "paper"], "other_law": env["dirs"][other, "paper"],
            "other_guid": env["dirs"][law, "equal-gain"]}


def _fuzz_once(env, law: str, data, stats: Counter) -> None:
    lay = env["layouts"][law, "paper"]
    logging_on = data.draw(st.booleans(), label="loggingOn")
    n_ops = data.draw(st.integers(1, MAX_OPS), label="number of calls")
    # NFTSMC1/2's equal-gain set is the paper set (the same FMU, the same GUID): its
    # instance's states are refused all the same, as another instance's
    m = Model(lay, logging_on)
    ops, expects = [], []
    for i in range(n_ops):
        drawn = data.draw(st_op(m), label=f"draw {i}")
        for op in drawn if isinstance(drawn, list) else [drawn]:
            expects.append(m.apply(op))
            ops.append(op)
        if not m.alive:
            break
    stats["sequences"] += 1
    stats["calls"] += len(ops)
    modes = [e["snap"].mode for e in expects if "snap" in e]
    stats[f"reached {MODE_NAMES[max(modes)] if modes else '-'}"] += 1
    reply = env["worker"].request({"cmd": "run", "dirs": _law_dirs(env, law), "ops": ops,
                                   "logging_on": logging_on})

    def fail(what: str) -> None:
        listing = "\n".join(f"  {k:2d} {op!r}" for k, op in enumerate(ops))
        raise AssertionError(f"{law}: {what}\nFXSMC_FUZZ_SEED={FUZZ_SEED}; the calls:\n"
                             f"{listing}")

    initial = decode_state(reply["initial"]["blob"], lay)
    if not _same(initial.vars, np.array(lay.start)) or initial.mode != INSTANTIATED:
        fail(f"a new instance is not in its start state: {_describe(lay, initial)}")
    if len(reply["results"]) != len(ops) and "exception" not in reply["results"][-1]:
        fail(f"{len(reply['results'])} results for {len(ops)} calls")
    for i, (op, e, r) in enumerate(zip(ops, expects, reply["results"], strict=False)):
        stats[f"{op[0]}->{'/'.join(STATUS_NAMES.get(x, '-') for x in e['status'])}"] += 1
        problems = check_call(lay, i, op, e, r)
        if problems:
            msgs = "\n".join(f"      log: {m}" for m in r.get("messages", []))
            fail(f"call {i} {op!r}:\n    " + "\n    ".join(problems) + (f"\n{msgs}" if msgs
                                                                          else ""))
    if reply["leaked"] or reply["bad_frees"]:
        fail(f"memory: {len(reply['leaked'])} blocks of the FMU left allocated after "
             f"fmi2FreeInstance ({sorted(reply['leaked'].values())} bytes), "
             f"{len(reply['bad_frees'])} frees of unknown pointers")


def _run_fuzz(env, law: str, n: int) -> None:
    @seed(FUZZ_SEED + support.LAWS.index(law))
    @settings(max_examples=max(1, round(SCALE * n)), deadline=None, database=None, print_blob=False,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                     HealthCheck.filter_too_much])
    @given(data=st.data())
    def fuzz(data):
        _fuzz_once(env, law, data, stats)

    stats: Counter = Counter()
    fuzz()
    print(f"\n{law} (FXSMC_FUZZ_SEED={FUZZ_SEED}): "
          + ", ".join(f"{k} {v}" for k, v in sorted(stats.items())))


def test_the_seed_is_fixed_unless_a_random_one_is_asked_for():
    assert fuzz_seed(None) == fuzz_seed("") == DEFAULT_FUZZ_SEED
    assert fuzz_seed("12345") == 12345
    drawn = {fuzz_seed("random") for _ in range(4)}
    assert len(drawn) > 1 and all(0 <= x < 2**32 for x in drawn)
    if not os.environ.get("FXSMC_FUZZ_SEED"):
        assert FUZZ_SEED == DEFAULT_FUZZ_SEED


@pytest.mark.parametrize("law", support.LAWS)
def test_fuzzed_call_sequences_behave_as_documented(fuzz_env, law):
    _run_fuzz(fuzz_env, law, EXAMPLES[law])


@pytest.mark.slow
@pytest.mark.parametrize("law", support.LAWS)
def test_fuzzed_call_sequences_behave_as_documented_long(fuzz_env, law):
    _run_fuzz(fuzz_env, law, SLOW_FACTOR * EXAMPLES[law])


def test_instantiate_free_cycles_do_not_grow_memory(fuzz_env, tmp_path):
    """1,000 instantiate/free cycles per law in a fresh process: RSS after 100 and 1,000."""
    worker = Worker(tmp_path)
    try:
        rows = [[float(x) for x in r] for r in support.input_sequence(3, 6)]
        reply = worker.request({"cmd": "memory", "marks": MEMORY_CYCLES, "rows": rows,
                                "dirs": {law: fuzz_env["dirs"][law, "paper"]
                                         for law in support.LAWS}}, timeout=600.0)
    finally:
        worker.close()
    lines, problems = [], []
    for label, r in reply.items():
        if r["live_after"] or r["bad_frees"] or len(r["rss"]) != len(MEMORY_CYCLES):
            problems.append(f"{label}: {r['live_after']} FMU blocks left allocated, "
                            f"{r['bad_frees']} bad frees, stopped after {r['cycles']} cycles")
            continue
        a, b = r["rss"]
        growth = (b - a) / 2**20
        lines.append(f"{label:18s} RSS after {MEMORY_CYCLES[0]} cycles {a / 2**20:7.2f} MB, "
                     f"after {MEMORY_CYCLES[1]} {b / 2**20:7.2f} MB: growth {growth:+.3f} MB")
        if growth >= RSS_GROWTH_BOUND_MB:
            problems.append(f"{label}: RSS grew by {growth:.2f} MB "
                            f">= {RSS_GROWTH_BOUND_MB} MB")
    print("\n" + "\n".join(lines))
    assert not problems, "\n".join(problems + lines)


if __name__ == "__main__" and sys.argv[1:] == ["--worker"]:
    _worker_main()
