"""What a real controller meets between the plant and the law: sensor noise, an encoder and a
measurement-to-torque delay (issue 23). Pure functions of (seed, step, channel), so every
loop that steps the law (in process, through the law's FMU, the Sensor FMU of the FMI
system) gives the same numbers.

    normal(seed, k, c)                 one N(0, 1) draw; c = 0..2: q of joints 1..3, 3..5: dq
    step_normals(splitmix64(seed), k, range(6))    the same draws for one step, 2.5x faster
    chain = MeasurementChain(n, h, noise_q=1e-4, noise_dq=1e-2, seed=0, encoder_counts=None)
    q_m, dq_m = chain.measure(k, q, dq)        # true (n,) rad, rad/s -> measured, at t_k = k h
    delay = TorqueDelay(d, n, m)
    tau, diag = delay.push(tau_k, diag_k)      # the law's output of step k-d; zeros for k < d

**The noise generator** is counter-based: value = f(seed, k, c), no state. On unsigned
64-bit integers (Python ints masked to 64 bits; `uint64_t` in C):

    splitmix64(x) = mix(x + 0x9E3779B97F4A7C15)     (one output of Vigna's SplitMix64)
    key(seed, k, c) = splitmix64(splitmix64(splitmix64(seed) ^ k) ^ c)
    u1 = ((key(seed, k, 2c) >> 11) + 1) 2^-53 in (0, 1],  u2 = (key(seed, k, 2c+1) >> 11) 2^-53
    n = sqrt(-2 log u1) cos(2 pi u2)                (Box-Muller, its cosine branch)

The floats are made with the `math` module's scalar libm calls (the C library the Sensor
FMU's C calls), not numpy's vector log/cos, which may differ in the last bit.

**The chain at step k** (joint j = 0 .. n-1; channels beyond 5 continue the pattern: q of
joint j is channel j, dq of joint j is channel n + j):
1. noise: q' = q_k + sigma_q n(seed, k, j), dq' = dq_k + sigma_dq n(seed, k, n + j). A sigma
   of 0 adds nothing (the value is passed on as it is, so -0.0 stays -0.0, and nothing is
   drawn);
2. encoder of N counts per revolution (if set): Delta = (2.0 pi) / N in double precision,
   count c_k = floor(q'/Delta + 0.5), q_m = c_k Delta; dq_m = (q_m,k - q_m,k-1) / h for
   k >= 1 and dq_m,0 = 0 (no previous count: the paper's arm starts at rest); the dq sensor
   (and its noise) is not used. Without an encoder q_m = q', dq_m = dq'.

**The delay of d steps**: the plant integrates [t_k, t_k+1] with tau_{k-d}, the law's torque
from the measurement of t_{k-d}, and the law's diagnostics travel with it (the recording's
s, a_cmd and observer estimates at t_k are those of the torque held, so that delta = ddq -
a_cmd pairs the plant's acceleration with the command that caused it, as a Jacobi master's
rows do). For k < d no measurement has reached the actuator yet, and the torque (and every
diagnostic) is **0.0**: what a Jacobi co-simulation master gives the plant
before the law's first output. fmpy 0.3.32's `simulate_ssp` (the `--schedule jacobi` run of
`cosim.system_run.run_ssp`) initialises every connector to 0.0 and applies no connection
before the first `fmi2DoStep`, so Plant.fmu's first step, [t_0, t_1], is taken with tau =
0.0; from then on the plant steps with the law's output read after the law's previous step.
That is d = 1 here, up to two differences of that schedule that no choice of the k < d
torque removes (tests/test_effects_jacobi.py measures them): the law's own inputs are 0.0 at
its first step (its output at t_1 is the law evaluated at q = dq = q_d = 0, where ours is
tau_0 from the measurement of t_0), and the output it reads after a step holds the law's
state advanced by that step (g(x_k+1, u_k) where ours is g(x_k, u_k); the same for a law
without state). With both out of the way (a stateless law whose first step is fed zeros)
our d = 1 loop is fmpy's run step for step: the torque to 1e-9 N m, q to 1e-12 rad over
0.5 s. The plain d = 1 run gives fmpy's Table 4 metrics (20 s) to 1.4 % for NFTSMC1, 2.3 %
for NFTSMC2 and 0.02 % for CTC, where d = 0 is 98 %, 97 % and 0.06 % away; for FxNTSMC both
are within 0.8 % in tracking, and fmpy's observer estimates are those of d = 0 (it reads
the state after the step). libcosim's fixed-step master (fmus/README.md) instead applies
the connections once at initialization: its first torque is tau_0, no delay at k = 0.

The law's initial state (its `reset`, e.g. the observer's x_0 = init(q, dq)) is formed
from the measurement of t_0, as a system whose law reads the sensor at initialization does.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

MASK64 = (1 << 64) - 1
GOLDEN = 0x9E3779B97F4A7C15
_M1, _M2 = 0xBF58476D1CE4E5B9, 0x94D049BB133111EB
TWO_POW_M53 = 2.0 ** -53
TWO_PI = 2.0 * math.pi
SEED_LIMIT = 1 << 63          # a seed is an int in [0, 2^63)


def splitmix64(x: int) -> int:
    """The 64-bit mix of SplitMix64 applied to x + golden gamma (all mod 2^64)."""
    x = (x + GOLDEN) & MASK64
    z = ((x ^ (x >> 30)) * _M1) & MASK64
    z = ((z ^ (z >> 27)) * _M2) & MASK64
    return z ^ (z >> 31)


def key(seed: int, k: int, c: int) -> int:
    """The 64-bit key of (seed, step k, counter c): three chained splitmix64 calls."""
    return splitmix64(splitmix64(splitmix64(seed) ^ k) ^ c)


def uniforms(seed: int, k: int, c: int) -> tuple[float, float]:
    """(u1 in (0, 1], u2 in [0, 1)): the top 53 bits of the keys of counters 2c and 2c + 1."""
    return (((key(seed, k, 2 * c) >> 11) + 1) * TWO_POW_M53,
            (key(seed, k, 2 * c + 1) >> 11) * TWO_POW_M53)


def normal(seed: int, k: int, c: int) -> float:
    """One standard normal draw n(seed, k, c) (Box-Muller on `uniforms`)."""
    u1, u2 = uniforms(seed, k, c)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(TWO_PI * u2)


def step_normals(seed_key: int, k: int, channels) -> list[float]:
    """`normal(seed, k, c)` for each c of `channels`, given seed_key = splitmix64(seed):
    the same numbers, the keys' shared first two mixes made once per step, not per draw."""
    sk = splitmix64(seed_key ^ k)
    out = []
    for c in channels:
        u1 = ((splitmix64(sk ^ (2 * c)) >> 11) + 1) * TWO_POW_M53
        u2 = (splitmix64(sk ^ (2 * c + 1)) >> 11) * TWO_POW_M53
        out.append(math.sqrt(-2.0 * math.log(u1)) * math.cos(TWO_PI * u2))
    return out


def encoder_delta(counts: int) -> float:
    """The encoder's resolution Delta = (2.0 pi) / N in rad, N counts per revolution."""
    return TWO_PI / counts


def quantise(q: float, delta: float) -> int:
    """The encoder's count of angle q (rad): floor(q / delta + 0.5), the nearest count."""
    return math.floor(q / delta + 0.5)


class MeasurementChain:
    """True (q_k, dq_k) -> measured (q_m, dq_m) at step k (module docstring).

    n               joints; q of joint j is noise channel j, dq of joint j channel n + j
    step_s          the controller period h (s), for the encoder's backward difference
    noise_q         sigma_q (rad) >= 0;  noise_dq: sigma_dq (rad/s) >= 0
    seed            the generator's seed, an int in [0, 2^63)
    encoder_counts  N >= 2 counts per revolution, or None (no encoder)

    State: the encoder's previous count (None before the first measurement, or after
    `reset`). `measure` is called once per step, k = 0, 1, ... in order.
    """

    def __init__(self, n: int, step_s: float, *, noise_q: float = 0.0, noise_dq: float = 0.0,
                 seed: int = 0, encoder_counts: int | None = None) -> None:
        self.n, self.h = int(n), float(step_s)
        self.noise_q, self.noise_dq = float(noise_q), float(noise_dq)
        self.seed = int(seed)
        if not 0 <= self.seed < SEED_LIMIT:
            raise ValueError(f"seed {seed!r} is not in [0, 2^63)")
        self._seed_key = splitmix64(self.seed)
        self._q_channels, self._dq_channels = range(self.n), range(self.n, 2 * self.n)
        self.encoder_counts = encoder_counts
        self.delta = None if encoder_counts is None else encoder_delta(int(encoder_counts))
        self._previous: int | None = None

    def reset(self) -> None:
        self._previous = None

    def measure(self, k: int, q, dq) -> tuple[np.ndarray, np.ndarray]:
        """(q_m, dq_m), each a new (n,) float64 array, from the true q, dq (n,) at step k."""
        n, key0 = self.n, self._seed_key
        qs = [float(v) for v in q]
        if self.noise_q != 0.0:
            sq = self.noise_q
            qs = [v + sq * x for v, x in zip(qs, step_normals(key0, k, self._q_channels),
                                             strict=True)]
        if self.delta is None:
            dqs = [float(v) for v in dq]
            if self.noise_dq != 0.0:
                sd = self.noise_dq
                dqs = [v + sd * x for v, x in zip(dqs, step_normals(key0, k, self._dq_channels),
                                                  strict=True)]
            return np.array(qs), np.array(dqs)
        delta, h = self.delta, self.h
        counts = [quantise(v, delta) for v in qs]
        q_m = [c * delta for c in counts]
        prev = self._previous
        dq_m = [0.0] * n if prev is None else [(q_m[j] - prev[j] * delta) / h for j in range(n)]
        self._previous = counts
        return np.array(q_m), np.array(dq_m)


class TorqueDelay:
    """The law's output as the plant side sees it over [t_k, t_k+1]: the torque (n,) and the
    diagnostics row (m,) the law gave at step k - d, zeros for k < d (nothing has arrived:
    a Jacobi master's connectors before the law's first output).

    `push(tau_k, diag_k)` is called once per step with the law's output and returns the pair
    to apply and record, float64 arrays (the same objects when d = 0)."""

    def __init__(self, steps: int, n: int, m: int) -> None:
        self.d = int(steps)
        self._queue: deque = deque((np.zeros(n), np.zeros(m)) for _ in range(self.d))

    def push(self, tau: np.ndarray, diag: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.d == 0:
            return tau, diag
        self._queue.append((np.array(tau, dtype=np.float64), np.array(diag, dtype=np.float64)))
        return self._queue.popleft()
