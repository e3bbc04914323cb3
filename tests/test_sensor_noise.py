"""The Sensor FMU's noise generator (fmus/c/fxsmc_noise.h) against Python, bit for bit.

The C text is compiled on its own here (the same text fmus/sensor_fmu.py puts into
Sensor.c, with the FMUs' floating-point flags) and called through ctypes. It is compared
with a transcription of issue 23's definition written in this file, independently of the
C code, over many (seed, k, c): seed 0 and 2^63 - 1, k up to 10^6.
"""

from __future__ import annotations

import ctypes
import math
import subprocess

import numpy as np
import pytest

from fmus.build import CFLAGS, find_compiler
from fmus.sensor_fmu import NOISE_SOURCE

MASK = (1 << 64) - 1
SEEDS = (0, 1, 2, 12345, 0x0123456789ABCDEF, 2 ** 32 - 1, 2 ** 32, 2 ** 62, 2 ** 63 - 1)


def splitmix64(x: int) -> int:
    x = (x + 0x9E3779B97F4A7C15) & MASK
    z = ((x ^ (x >> 30)) * 0xBF58476D1CE4E5B9) & MASK
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK
    return z ^ (z >> 31)


def key(seed: int, k: int, c: int) -> int:
    return splitmix64(splitmix64(splitmix64(seed) ^ k) ^ c)


def noise(seed: int, k: int, c: int) -> float:
    u1 = ((key(seed, k, 2 * c) >> 11) + 1) * 2.0 ** -53
    u2 = (key(seed, k, 2 * c + 1) >> 11) * 2.0 ** -53
    return math.sqrt(-2.0 * math.log(u1)) * math.cos((2.0 * math.pi) * u2)


WRAPPER = r"""
#include "fxsmc_fp.h"
#include "fxsmc_noise.h"
#include <stddef.h>
__attribute__((visibility("default")))
void fx_noise_many(size_t m, const uint64_t* seed, const uint64_t* k, const uint64_t* c,
                   double* out) {
    size_t i;
    for (i = 0; i < m; i++) out[i] = fx_noise(seed[i], k[i], c[i]);
}
__attribute__((visibility("default")))
uint64_t fx_splitmix64_of(uint64_t x) { return fx_splitmix64(x); }
__attribute__((visibility("default")))
void fx_measure_of(int n, uint64_t seed, uint64_t k, double sq, double sdq, long counts,
                   const double* q, const double* dq, const double* prev, double h,
                   double* qm, double* dqm) {
    fx_measure(n, seed, k, sq, sdq, counts, q, dq, prev, h, qm, dqm);
}
"""


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    d = tmp_path_factory.mktemp("noise")
    (d / "fxsmc_noise.h").write_text(NOISE_SOURCE.read_text(encoding="utf-8"))
    (d / "fxsmc_fp.h").write_text((NOISE_SOURCE.parent / "fxsmc_fp.h").read_text())
    (d / "wrap.c").write_text(WRAPPER)
    so = d / "noise.so"
    flags = [f for f in CFLAGS if f != "-fvisibility=hidden"]
    subprocess.run([find_compiler(), *flags, "-shared", "-I.", "-o", str(so), "wrap.c", "-lm"],
                   cwd=d, check=True, capture_output=True)
    lib = ctypes.CDLL(str(so))
    u64 = np.ctypeslib.ndpointer(np.uint64, flags="C")
    f64 = np.ctypeslib.ndpointer(np.float64, flags="C")
    lib.fx_noise_many.argtypes = [ctypes.c_size_t, u64, u64, u64, f64]
    lib.fx_splitmix64_of.argtypes = [ctypes.c_uint64]
    lib.fx_splitmix64_of.restype = ctypes.c_uint64
    lib.fx_measure_of.argtypes = [ctypes.c_int, ctypes.c_uint64, ctypes.c_uint64,
                                  ctypes.c_double, ctypes.c_double, ctypes.c_long, f64, f64,
                                  f64, ctypes.c_double, f64, f64]
    return lib


def c_noise(lib, triples) -> np.ndarray:
    s, k, c = (np.ascontiguousarray([t[i] for t in triples], dtype=np.uint64) for i in range(3))
    out = np.empty(len(triples))
    lib.fx_noise_many(len(triples), s, k, c, out)
    return out


def test_splitmix64_matches_the_published_sequence(lib):
    # Vigna's splitmix64.c from state 0: the first outputs are the state advanced by the
    # golden gamma and mixed; published first value 0xE220A8397B1DCDAF
    assert lib.fx_splitmix64_of(0) == splitmix64(0) == 0xE220A8397B1DCDAF
    assert lib.fx_splitmix64_of(0x9E3779B97F4A7C15) == splitmix64(0x9E3779B97F4A7C15) \
        == 0x6E789E6AA1B965F4
    x = 0xDEADBEEF
    for _ in range(1000):
        assert lib.fx_splitmix64_of(x) == splitmix64(x)
        x = splitmix64(x)


def triples():
    rng = np.random.default_rng(23)
    out = [(s, k, c) for s in SEEDS for k in (0, 1, 2, 999, 10 ** 6 - 1, 10 ** 6)
           for c in range(6)]
    out += [(s, int(k), int(c)) for s in SEEDS
            for k, c in zip(rng.integers(0, 10 ** 6 + 1, 400), rng.integers(0, 6, 400),
                            strict=True)]
    out += [(int(s), int(k), int(c)) for s, k, c in
            zip(rng.integers(0, 2 ** 63, 3000, dtype=np.uint64),
                rng.integers(0, 10 ** 6 + 1, 3000), rng.integers(0, 64, 3000), strict=True)]
    out += [(7, k, c) for k in range(0, 10 ** 6 + 1, 997) for c in (0, 5)]
    return out


def test_c_generator_equals_python_bit_for_bit(lib):
    t = triples()
    got = c_noise(lib, t)
    want = np.array([noise(*x) for x in t])
    assert got.tobytes() == want.tobytes(), (
        f"{int(np.sum(got != want))} of {len(t)} differ, first at "
        f"{t[int(np.argmax(got != want))]}")


def test_the_numbers_are_standard_normal(lib):
    # not a proof of quality: the moments and the tails of 200 000 draws of one seed
    t = [(5, k, c) for k in range(100_000) for c in (0, 3)]
    x = c_noise(lib, t)
    assert abs(x.mean()) < 0.01 and abs(x.std() - 1.0) < 0.01
    assert abs(np.mean(np.abs(x) > 1.96) - 0.05) < 0.003
    # channels and seeds are different streams
    a, b = x[0::2], x[1::2]
    assert abs(np.corrcoef(a, b)[0, 1]) < 0.01
    other = c_noise(lib, [(6, k, 0) for k in range(100_000)])
    assert abs(np.corrcoef(a, other)[0, 1]) < 0.01


def py_measure(n, seed, k, sq, sdq, counts, q, dq, prev, h):
    """Issue 23's measurement chain, steps 2 and 3, transcribed."""
    qn = [q[j] + sq * noise(seed, k, j) if sq != 0.0 else q[j] for j in range(n)]
    if counts:
        delta = 2.0 * math.pi / counts
        qm = [math.floor(x / delta + 0.5) * delta for x in qn]
        dqm = [0.0 if k == 0 else (qm[j] - prev[j]) / h for j in range(n)]
    else:
        qm = qn
        dqm = [dq[j] + sdq * noise(seed, k, n + j) if sdq != 0.0 else dq[j] for j in range(n)]
    return np.array(qm), np.array(dqm)


@pytest.mark.parametrize("counts", [0, 2, 4096, 2 ** 20])
@pytest.mark.parametrize("sq,sdq", [(0.0, 0.0), (1e-4, 1e-2), (1e-3, 0.0)])
def test_c_measurement_equals_python(lib, counts, sq, sdq):
    rng = np.random.default_rng(counts + int(sq * 1e6))
    n, h = 3, 1e-3
    prev = rng.uniform(-3, 3, n)
    for k in (0, 1, 17, 10 ** 6):
        q, dq = rng.uniform(-3, 3, n), rng.uniform(-5, 5, n)
        qm, dqm = np.empty(n), np.empty(n)
        lib.fx_measure_of(n, 2 ** 63 - 1, k, sq, sdq, counts, q, dq, prev, h, qm, dqm)
        wq, wdq = py_measure(n, 2 ** 63 - 1, k, sq, sdq, counts, q, dq, prev, h)
        assert qm.tobytes() == wq.tobytes() and dqm.tobytes() == wdq.tobytes()
        if sq == sdq == 0.0 and counts == 0:
            assert qm.tobytes() == q.tobytes() and dqm.tobytes() == dq.tobytes()


def test_c_generator_equals_cosim_sensors_bit_for_bit(lib):
    """The C generator against the loop's own (cosim.sensor, the effects' reference) over
    the same (seed, k, c), and its chain against MeasurementChain on random states."""
    from cosim.sensor import MeasurementChain, normal

    t = triples()
    ours = np.array([normal(*x) for x in t])
    assert c_noise(lib, t).tobytes() == ours.tobytes()
    rng = np.random.default_rng(5)
    n, h = 3, 2e-3
    for counts in (None, 2 ** 12):
        chain = MeasurementChain(n, h, noise_q=1e-3, noise_dq=1e-1, seed=2 ** 63 - 1,
                                 encoder_counts=counts)
        prev = np.zeros(n)
        for k in range(200):
            q, dq = rng.uniform(-4, 4, n), rng.uniform(-9, 9, n)
            qm, dqm = np.empty(n), np.empty(n)
            lib.fx_measure_of(n, 2 ** 63 - 1, k, 1e-3, 1e-1, counts or 0, q, dq, prev, h, qm,
                              dqm)
            wq, wdq = chain.measure(k, q, dq)
            assert qm.tobytes() == wq.tobytes() and dqm.tobytes() == wdq.tobytes(), k
            prev = qm
