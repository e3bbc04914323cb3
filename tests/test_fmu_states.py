"""FMU states belong to the instance that made them (issue 20, item 7).

FMI 2.0 instances may come with different allocators (`allocateMemory`/`freeMemory` of
their own host), so a state of instance A handed to instance B must be refused by B (set,
free, serialize, its size, reused by get or deserialize), never freed with B's allocator
nor overwritten, and A must still find it intact. A pointer that is no state of ours (a
block of the test's own with a wrong tag, or with the old tag) is refused the same way,
and a state the host never freed is freed with the instance (fmi2FreeInstance frees "all
the allocated memory"). The FMI 3.0 FMUs share the rule (one core, fmus/c/fxsmc_core.c).
"""

from __future__ import annotations

import ctypes
import struct

import pytest
from fmpy import extract

from fmus.build import build_fmu
from tests.fmu_host import support

OK, ERROR = 0, 3
OLD_TAG = struct.pack("<I", 0x46585354)  # the tag every state carried before (any instance)


class Allocator:
    """One host's allocateMemory/freeMemory: libc calloc/free with its own bookkeeping.
    A free of a block it did not hand out is recorded and not passed on."""

    def __init__(self) -> None:
        libc = ctypes.CDLL(None)
        self._calloc, self._free = libc.calloc, libc.free
        self._calloc.restype, self._calloc.argtypes = ctypes.c_void_p, [ctypes.c_size_t] * 2
        self._free.restype, self._free.argtypes = None, [ctypes.c_void_p]
        self.live: set[int] = set()
        self.foreign_frees: list[int] = []

    def alloc(self, n, size):
        p = self._calloc(n, size)
        if p:
            self.live.add(p)
        return p

    def free(self, p) -> None:
        if not p:
            return
        if p not in self.live:
            self.foreign_frees.append(p)
            return
        self.live.discard(p)
        self._free(p)


@pytest.fixture(scope="module")
def fmi2_dir(tmp_path_factory) -> str:
    return extract(str(support.fmu_path(tmp_path_factory, "NFTSMC1")),
                   unzipdir=str(tmp_path_factory.mktemp("states2")))


@pytest.fixture(scope="module")
def fmi3_dir(tmp_path_factory) -> str:
    out = tmp_path_factory.mktemp("states3-fmu") / "NFTSMC1.fmu"
    build_fmu("NFTSMC1", support.urdf_text(3), out, fmi_version=3)
    return extract(str(out), unzipdir=str(tmp_path_factory.mktemp("states3")))


def _session2(directory: str, name: str, allocator: Allocator, monkeypatch):
    """An FMI 2.0 instance whose host allocator is `allocator` (FMUSession takes
    fmpy.calloc / fmpy.free when it instantiates)."""
    import fmpy

    from fmus.session import FMUSession

    with monkeypatch.context() as m:
        m.setattr(fmpy, "calloc", allocator.alloc)
        m.setattr(fmpy, "free", allocator.free)
        return FMUSession(directory, instance_name=name)


def _run(s, steps: int, api: int) -> None:
    if api == 2:
        s.fmu.setupExperiment(startTime=0.0)
    s.fmu.enterInitializationMode(**({"startTime": 0.0} if api == 3 else {}))
    s.fmu.exitInitializationMode()
    for k in range(steps):
        s.fmu.doStep(k * 1e-3, 1e-3)


class Calls:
    """The state functions of one instance by their FMI names, statuses returned."""

    def __init__(self, s, api: int) -> None:
        self.s, self.p = s, f"fmi{api}"
        self.cap = "State" if api == 3 else "state"
        self.deser = "fmi3DeserializeFMUState" if api == 3 else "fmi2DeSerializeFMUstate"
        # fmpy's argument types: fmi3Byte* is uint8_t*, fmi2Byte* is char*
        self.byte = ctypes.c_uint8 if api == 3 else ctypes.c_char

    def _buffer(self, data: bytes):
        return (self.byte * len(data)).from_buffer_copy(data)

    def get(self, ptr: ctypes.c_void_p) -> int:
        return self.s.status(f"{self.p}GetFMU{self.cap}", ctypes.byref(ptr))

    def set(self, state) -> int:
        return self.s.status(f"{self.p}SetFMU{self.cap}", ctypes.c_void_p(state))

    def free(self, ptr: ctypes.c_void_p) -> int:
        return self.s.status(f"{self.p}FreeFMU{self.cap}", ctypes.byref(ptr))

    def size(self, state) -> tuple[int, int]:
        n = ctypes.c_size_t()
        st = self.s.status(f"{self.p}SerializedFMU{self.cap}Size", ctypes.c_void_p(state),
                           ctypes.byref(n))
        return st, n.value

    def serialize(self, state, n: int) -> tuple[int, bytes]:
        buf = self._buffer(bytes(n))
        st = self.s.status(f"{self.p}SerializeFMU{self.cap}", ctypes.c_void_p(state), buf, n)
        return st, bytes(buf)

    def deserialize(self, blob: bytes, ptr: ctypes.c_void_p) -> int:
        buf = self._buffer(blob)
        return self.s.status(self.deser, buf, len(blob), ctypes.byref(ptr))


def _refuses_everything(b: Calls, state: int, blob: bytes) -> list[str]:
    """Every state call of instance `b` with `state` (not one of b's): the problems."""
    problems = []
    n0 = len(b.s.messages)
    if b.set(state) != ERROR:
        problems.append("set accepted it")
    if b.size(state)[0] != ERROR:
        problems.append("its serialized size was given")
    if b.serialize(state, len(blob))[0] != ERROR:
        problems.append("serialize accepted it")
    ptr = ctypes.c_void_p(state)
    if b.free(ptr) != ERROR or ptr.value != state:
        problems.append("free accepted it")
    ptr = ctypes.c_void_p(state)
    if b.get(ptr) != ERROR or ptr.value != state:
        problems.append("get reused it")
    ptr = ctypes.c_void_p(state)
    if b.deserialize(blob, ptr) != ERROR or ptr.value != state:
        problems.append("deserialize overwrote it")
    refusals = [m for st, _, m in b.s.messages[n0:] if st == ERROR]
    if len(refusals) != 6 or not all("not a state of this instance" in m for m in refusals):
        problems.append(f"the refusals do not say why: {refusals}")
    return problems


def test_fmi2_state_of_another_instance_is_refused_not_freed(fmi2_dir, monkeypatch):
    alloc_a, alloc_b = Allocator(), Allocator()
    a = _session2(fmi2_dir, "A", alloc_a, monkeypatch)
    b = _session2(fmi2_dir, "B", alloc_b, monkeypatch)
    try:
        _run(a, 20, 2)
        _run(b, 3, 2)
        ca, cb = Calls(a, 2), Calls(b, 2)
        sa = ctypes.c_void_p()
        assert ca.get(sa) == OK and sa.value in alloc_a.live
        st, n = ca.size(sa.value)
        st2, blob = ca.serialize(sa.value, n)
        assert st == st2 == OK
        assert _refuses_everything(cb, sa.value, blob) == []
        assert alloc_b.foreign_frees == [] and alloc_a.foreign_frees == []
        # A's state is intact and A's own: same bytes, restorable, freed by A's allocator
        assert ca.serialize(sa.value, n) == (OK, blob)
        assert ca.set(sa.value) == OK
        # the serialized form is the FMU's, not the instance's: B may deserialize it
        sb = ctypes.c_void_p()
        assert cb.deserialize(blob, sb) == OK and sb.value in alloc_b.live
        assert cb.set(sb.value) == OK and cb.serialize(sb.value, n) == (OK, blob)
        assert cb.free(sb) == OK and sb.value is None
        ptr = ctypes.c_void_p(sa.value)
        assert ca.free(ptr) == OK and ptr.value is None and sa.value not in alloc_a.live
    finally:
        a.close()
        b.close()
    assert alloc_a.foreign_frees == alloc_b.foreign_frees == []


def test_fmi2_bogus_pointers_are_refused(fmi2_dir, monkeypatch):
    alloc = Allocator()
    s = _session2(fmi2_dir, "A", alloc, monkeypatch)
    try:
        _run(s, 2, 2)
        c = Calls(s, 2)
        st_ = ctypes.c_void_p()
        assert c.get(st_) == OK
        _, n = c.size(st_.value)
        _, blob = c.serialize(st_.value, n)
        for fill in (b"\xab" * 4096, OLD_TAG + bytes(4092)):  # a wrong tag; the old tag
            block = ctypes.create_string_buffer(fill, len(fill))
            assert _refuses_everything(c, ctypes.addressof(block), blob) == []
            assert block.raw == fill  # never written
        assert alloc.foreign_frees == []
    finally:
        s.close()


def test_fmi2_free_instance_frees_the_states_left(fmi2_dir, monkeypatch):
    alloc = Allocator()
    s = _session2(fmi2_dir, "A", alloc, monkeypatch)
    c = Calls(s, 2)
    _run(s, 2, 2)
    states = [ctypes.c_void_p() for _ in range(3)]
    for p in states:
        assert c.get(p) == OK
    assert c.free(states[1]) == OK  # one freed by the host, two left to the instance
    s.close()
    assert alloc.live == set() and alloc.foreign_frees == []


def test_fmi3_state_of_another_instance_is_refused_not_freed(fmi3_dir):
    from fmus.session import FMUSession

    with FMUSession(fmi3_dir, instance_name="A") as a, \
            FMUSession(fmi3_dir, instance_name="B") as b:
        _run(a, 20, 3)
        _run(b, 3, 3)
        ca, cb = Calls(a, 3), Calls(b, 3)
        sa = ctypes.c_void_p()
        assert ca.get(sa) == OK
        _, n = ca.size(sa.value)
        _, blob = ca.serialize(sa.value, n)
        assert _refuses_everything(cb, sa.value, blob) == []
        assert ca.serialize(sa.value, n) == (OK, blob)
        assert ca.set(sa.value) == OK
        for fill in (b"\xab" * 4096, OLD_TAG + bytes(4092)):
            block = ctypes.create_string_buffer(fill, len(fill))
            assert _refuses_everything(ca, ctypes.addressof(block), blob) == []
            assert block.raw == fill
        ptr = ctypes.c_void_p(sa.value)
        assert ca.free(ptr) == OK and ptr.value is None
