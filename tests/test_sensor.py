"""The implementation effects' building blocks (cosim/sensor.py, issue 23): the counter-based
noise generator's numbers and statistics, the encoder's arithmetic, the torque delay, and
the Scenario fields that switch them on (off by default, absent from today's scenarios)."""

from __future__ import annotations

import math
import subprocess

import numpy as np
import pytest
from scipy import stats

from cosim import sensor
from cosim.scenario import EFFECT_DEFAULTS, Scenario, ScenarioError

N_DRAWS = 10 ** 5
# tolerances: 5 standard errors of the statistic on the sample at hand (a correct normal
# generator fails one of these with probability ~1e-6 each)
Z = 5.0


def test_splitmix64_is_vignas_sequence():
    """SplitMix64 from state 0 (Vigna's splitmix64.c, `next()` three times): the state
    advances by the golden gamma, each output is the mix of the new state."""
    expected = [0xE220A8397B1DCDAF, 0x6E789E6AA1B965F4, 0x06C45D188009454F]
    got = [sensor.splitmix64(i * sensor.GOLDEN & sensor.MASK64) for i in range(3)]
    assert got == expected
    # arithmetic mod 2^64 at the top of the range
    assert 0 <= sensor.splitmix64(sensor.MASK64) <= sensor.MASK64


def test_key_and_uniforms_follow_the_definition():
    seed, k, c = 2 ** 63 - 1, 10 ** 6, 5
    s = sensor.splitmix64
    assert sensor.key(seed, k, c) == s(s(s(seed) ^ k) ^ c)
    u1, u2 = sensor.uniforms(seed, k, c)
    assert u1 == ((sensor.key(seed, k, 10) >> 11) + 1) / 2 ** 53
    assert u2 == (sensor.key(seed, k, 11) >> 11) / 2 ** 53
    assert 0.0 < u1 <= 1.0 and 0.0 <= u2 < 1.0
    assert sensor.normal(seed, k, c) == math.sqrt(-2.0 * math.log(u1)) * math.cos(
        2.0 * math.pi * u2)


def _draws(seed: int, steps: int, channels: int = 6) -> np.ndarray:
    return np.array([[sensor.normal(seed, k, c) for c in range(channels)]
                     for k in range(steps)])


@pytest.fixture(scope="module")
def draws() -> np.ndarray:
    """(steps, 6) draws of seed 12345, 10^5 in all."""
    return _draws(12345, N_DRAWS // 6)


def test_mean_variance_and_distribution_of_1e5_draws(draws):
    x = draws.ravel()
    n = x.size
    assert abs(x.mean()) <= Z / math.sqrt(n)
    assert abs(x.var() - 1.0) <= Z * math.sqrt(2.0 / n)      # var of s^2 for N(0,1): 2/n
    # skewness (se sqrt(6/n)) and excess kurtosis (se sqrt(24/n))
    assert abs(stats.skew(x)) <= Z * math.sqrt(6.0 / n)
    assert abs(stats.kurtosis(x)) <= Z * math.sqrt(24.0 / n)
    assert stats.kstest(x, "norm").pvalue > 1e-4


def test_channels_steps_and_seeds_are_uncorrelated(draws):
    m = draws.shape[0]
    tol = Z / math.sqrt(m)                     # se of a sample correlation near 0: 1/sqrt(m)
    r = np.corrcoef(draws.T)
    off = r[~np.eye(6, dtype=bool)]
    assert np.abs(off).max() <= tol, r
    for c in range(6):                         # one step apart, and ten
        for lag in (1, 10):
            assert abs(np.corrcoef(draws[:-lag, c], draws[lag:, c])[0, 1]) <= tol
    # the squares too (independence, not only no linear correlation)
    r2 = np.corrcoef((draws ** 2).T)[~np.eye(6, dtype=bool)]
    assert np.abs(r2).max() <= tol
    # neighbouring seeds give unrelated sequences
    other = _draws(12346, 4000)
    assert abs(np.corrcoef(other[:, 0], draws[:4000, 0])[0, 1]) <= Z / math.sqrt(4000)


def test_step_normals_are_the_draws_one_by_one():
    for seed in (0, 5, 2 ** 63 - 1):
        for k in (0, 3, 10 ** 6):
            assert sensor.step_normals(sensor.splitmix64(seed), k, range(6)) == [
                sensor.normal(seed, k, c) for c in range(6)]


def test_extreme_seeds_and_large_steps_are_valid_draws():
    for seed in (0, 1, 2 ** 63 - 1):
        x = np.array([sensor.normal(seed, k, c) for k in range(10 ** 6 - 500, 10 ** 6 + 500)
                      for c in range(6)])
        assert np.isfinite(x).all()
        assert abs(x.mean()) <= Z / math.sqrt(x.size)
        assert abs(x.var() - 1.0) <= Z * math.sqrt(2.0 / x.size)
    assert sensor.normal(0, 0, 0) != sensor.normal(1, 0, 0)
    assert sensor.normal(0, 0, 0) != sensor.normal(0, 1, 0)
    assert sensor.normal(0, 0, 0) != sensor.normal(0, 0, 1)


C_REFERENCE = r"""
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
static uint64_t mix(uint64_t x) {
    uint64_t z;
    x += 0x9E3779B97F4A7C15ULL;
    z = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    return z ^ (z >> 31);
}
static uint64_t key(uint64_t s, uint64_t k, uint64_t c) { return mix(mix(mix(s) ^ k) ^ c); }
int main(int argc, char** argv) {   /* lines "seed k c" on stdin -> %a of n */
    unsigned long long s, k, c;
    (void)argc; (void)argv;
    while (scanf("%llu %llu %llu", &s, &k, &c) == 3) {
        double u1 = (double)((key(s, k, 2 * c) >> 11) + 1) * 0x1p-53;
        double u2 = (double)(key(s, k, 2 * c + 1) >> 11) * 0x1p-53;
        printf("%a\n", sqrt(-2.0 * log(u1)) * cos((2.0 * M_PI) * u2));
    }
    return 0;
}
"""


def test_python_draws_equal_a_c_libm_implementation_bit_for_bit(tmp_path):
    """The definition written in C (uint64_t, libm, no fast-math), as the Sensor FMU's C
    is: every draw equal, for seeds 0, 2^63 - 1 and others, k up to 10^6, six channels."""
    from fmus.build import find_compiler

    src = tmp_path / "ref.c"
    src.write_text(C_REFERENCE, encoding="ascii")
    exe = tmp_path / "ref"
    subprocess.run([find_compiler(), "-O2", "-std=c99", "-D_DEFAULT_SOURCE", str(src), "-o",
                    str(exe), "-lm"], check=True, capture_output=True)
    rng = np.random.default_rng(7)
    cases = [(s, k, c) for s in (0, 1, 2 ** 63 - 1) for k in (0, 1, 999_999, 10 ** 6)
             for c in range(6)]
    cases += [(int(s), int(k), int(c)) for s, k, c in zip(
        rng.integers(0, 2 ** 63, 3000, dtype=np.uint64), rng.integers(0, 10 ** 6 + 1, 3000),
        rng.integers(0, 6, 3000), strict=True)]
    out = subprocess.run([str(exe)], input="".join(f"{s} {k} {c}\n" for s, k, c in cases),
                         capture_output=True, text=True, check=True).stdout.split()
    assert len(out) == len(cases)
    for (s, k, c), text in zip(cases, out, strict=True):
        assert float.fromhex(text) == sensor.normal(s, k, c), (s, k, c)


def test_encoder_arithmetic_by_hand():
    """N = 4: Delta = pi/2. Hand-worked counts floor(q / Delta + 0.5) and the backward
    difference of the quantised angle over h = 1 ms."""
    ch = sensor.MeasurementChain(3, 1e-3, encoder_counts=4)
    d = math.pi / 2
    assert ch.delta == d
    # 0.8 / (pi/2) = 0.509 -> 1; -0.8 -> -1 (floor(-0.009)); 0.78 / (pi/2) = 0.4966 -> 0
    q_m, dq_m = ch.measure(0, np.array([0.8, -0.8, 0.78]), np.array([5.0, 5.0, 5.0]))
    assert q_m.tolist() == [d, -d, 0.0]
    assert dq_m.tolist() == [0.0, 0.0, 0.0]      # no previous count; dq is not read
    # half a count rounds up: q = pi/4 exactly on the boundary gives count 1
    q_m, dq_m = ch.measure(1, np.array([2.4, -0.8, math.pi / 4]), np.zeros(3))
    # 2.4 / (pi/2) = 1.528 -> 2; counts (2, -1, 1) after (1, -1, 0)
    assert q_m.tolist() == [2 * d, -d, d]
    assert dq_m.tolist() == [(2 * d - d) / 1e-3, 0.0, (d - 0.0) / 1e-3]
    assert dq_m[0] == pytest.approx(1570.796326794897, rel=1e-15)
    ch.reset()
    assert ch.measure(2, np.zeros(3), np.zeros(3))[1].tolist() == [0.0, 0.0, 0.0]
    # a fine encoder: 2^20 counts, q = 1 rad -> count 166886 (1 / (2 pi / 2^20) = 166886.05)
    fine = sensor.MeasurementChain(1, 1e-3, encoder_counts=2 ** 20)
    assert fine.measure(0, [1.0], [0.0])[0][0] == 166886 * (2 * math.pi / 2 ** 20)


def test_noise_then_encoder_and_the_channels_each_joint_uses():
    n, seed, k = 3, 99, 17
    ch = sensor.MeasurementChain(n, 1e-3, noise_q=1e-3, noise_dq=1e-1, seed=seed)
    q, dq = np.array([0.1, 0.2, 0.3]), np.array([-1.0, 0.0, 1.0])
    q_m, dq_m = ch.measure(k, q, dq)
    for j in range(n):
        assert q_m[j] == q[j] + 1e-3 * sensor.normal(seed, k, j)
        assert dq_m[j] == dq[j] + 1e-1 * sensor.normal(seed, k, 3 + j)
    enc = sensor.MeasurementChain(n, 1e-3, noise_q=1e-3, noise_dq=1e-1, seed=seed,
                                  encoder_counts=4096)
    q_e, dq_e = enc.measure(k, q, dq)
    delta = 2 * math.pi / 4096
    assert q_e.tolist() == [math.floor(v / delta + 0.5) * delta for v in q_m]
    assert dq_e.tolist() == [0.0] * 3
    # a sigma of 0 leaves the value as it is (also -0.0)
    off = sensor.MeasurementChain(1, 1e-3, noise_dq=1.0)
    got = off.measure(0, np.array([-0.0]), np.array([0.0]))[0][0]
    assert got == 0.0 and math.copysign(1.0, got) == -1.0


def test_torque_delay():
    d = sensor.TorqueDelay(2, 3, 2)
    taus = [np.full(3, float(k + 1)) for k in range(5)]
    diags = [np.full(2, -float(k + 1)) for k in range(5)]
    out = [d.push(t, g) for t, g in zip(taus, diags, strict=True)]
    assert [t.tolist() for t, _ in out] == [[0.0] * 3, [0.0] * 3, [1.0] * 3, [2.0] * 3,
                                            [3.0] * 3]
    assert [g.tolist() for _, g in out] == [[0.0] * 2, [0.0] * 2, [-1.0] * 2, [-2.0] * 2,
                                            [-3.0] * 2]
    # the queue holds copies: a controller that reuses its buffer cannot change the past
    buf = np.ones(3)
    d1 = sensor.TorqueDelay(1, 3, 0)
    d1.push(buf, np.zeros(0))
    buf[:] = 7.0
    assert d1.push(buf, np.zeros(0))[0].tolist() == [1.0] * 3
    same = sensor.TorqueDelay(0, 3, 2)
    got = same.push(taus[0], diags[0])
    assert got[0] is taus[0] and got[1] is diags[0]


def test_effect_fields_default_off_and_absent_from_todays_scenarios():
    sc = Scenario()
    assert not sc.effects_on
    d = sc.to_dict()
    assert not set(EFFECT_DEFAULTS) & set(d)
    on = Scenario(delay_steps=2, noise_q=1e-4, noise_dq=0, noise_seed=5, encoder_counts=4096,
                  substep_s=1e-4, step_s=2e-3)
    assert on.effects_on and on.substeps == 20
    back = on.to_dict()
    assert {k: back.get(k) for k in EFFECT_DEFAULTS} == {
        "substep_s": 1e-4, "delay_steps": 2, "noise_q": 1e-4, "noise_dq": None,
        "noise_seed": 5, "encoder_counts": 4096}
    assert Scenario.from_dict(back) == on
    assert Scenario(noise_seed=3).effects_on is False      # a seed alone draws nothing


@pytest.mark.parametrize(("kw", "message"), [
    ({"delay_steps": -1}, "delay_steps: must be an integer >= 0 (controller steps), got -1"),
    ({"delay_steps": 1.5}, "delay_steps: must be an integer >= 0 (controller steps), got 1.5"),
    ({"delay_steps": True}, "delay_steps: must be an integer >= 0"),
    ({"noise_q": -1e-3}, "noise_q: must be a finite number >= 0 (rad), got -0.001"),
    ({"noise_dq": math.inf}, "noise_dq: must be a finite number >= 0 (rad/s), got inf"),
    ({"noise_seed": 2 ** 63}, "noise_seed: must be an integer in [0, 2^63), got "
                              "9223372036854775808"),
    ({"noise_seed": -1}, "noise_seed: must be an integer in [0, 2^63), got -1"),
    ({"encoder_counts": 1}, "encoder_counts: must be an integer >= 2 (counts per "
                            "revolution), got 1"),
    ({"encoder_counts": 4096.0}, "encoder_counts: must be an integer >= 2"),
    ({"substep_s": 0.0}, "substep_s: must be a finite number > 0 (s), got 0.0"),
    ({"substep_s": 3e-4}, "substep_s: 0.0003 does not divide step_s 0.001 into a whole "
                          "number of substeps"),
    ({"substep_s": 2e-3}, "substep_s: 0.002 does not divide step_s 0.001"),
    ({"substep_s": 1e-4, "substeps": 7}, "substeps: 7 disagrees with step_s / substep_s = "
                                         "10 (0.001 / 0.0001); give one of them"),
])
def test_bad_effect_fields_name_the_field_and_the_value(kw, message):
    with pytest.raises(ScenarioError) as err:
        Scenario(**kw)
    assert len(err.value.problems) == 1 and err.value.problems[0].startswith(message)


def test_substep_held_while_h_varies():
    """The study's case: the plant's substep at 0.1 ms for every h; an h that is an integer
    multiple up to rounding (0.0005 / 0.0001 = 4.999999999999999) is accepted."""
    for h, n in ((5e-4, 5), (1e-3, 10), (2e-3, 20), (5e-3, 50)):
        assert Scenario(step_s=h, substep_s=1e-4).substeps == n
    assert Scenario(step_s=1e-3, substep_s=1e-4, substeps=10).substeps == 10
    with pytest.raises(ScenarioError, match="does not divide"):
        Scenario(step_s=1.5e-3 * (1 + 1e-8), substep_s=1e-4)
    two = Scenario.from_dict({"noise_q": 1, "noise_dq": 0}, where="defaults")
    assert two.noise_q == 1.0 and isinstance(two.noise_q, float)
