/* fxsmc_noise.h - the measurement chain of the Sensor FMU: counter-based Gaussian noise and
 * the encoder.
 *
 * Written for this project (fmus/ of the fxsmc reproduction). fmus/sensor_fmu.py puts this
 * text into Sensor.c; tests/test_sensor_noise.py compiles it on its own and compares it with
 * the Python generator bit for bit. The noise is a pure function of (seed, step k, channel
 * c), so any loop that knows k draws the same numbers (channels 0..n-1: q of joints 1..n,
 * n..2n-1: dq):
 *
 *     splitmix64(x) = mix of x + 0x9E3779B97F4A7C15 (three xor-shift-multiply rounds)
 *     key(seed, k, c) = splitmix64(splitmix64(splitmix64(seed) ^ k) ^ c)
 *     u1 = ((key(seed, k, 2c) >> 11) + 1) 2^-53 in (0, 1],  u2 = (key(seed, k, 2c+1) >> 11)
 *     2^-53 in [0, 1),  n = sqrt(-2 log u1) cos(2 pi u2)     (Box-Muller, one of the pair)
 *
 * All integer arithmetic modulo 2^64 (uint64_t); the floating point in the order written,
 * with libm's log, cos, sqrt: compiled without fast-math and without FMA contraction
 * (fxsmc_fp.h, the build's -ffp-contract=off), it gives Python's math-module values.
 */
#ifndef FXSMC_NOISE_H
#define FXSMC_NOISE_H

#include <math.h>
#include <stdint.h>

/* pi as the double Python's math.pi is (M_PI is not C99) */
#define FX_PI 3.141592653589793

static uint64_t fx_splitmix64(uint64_t x) {
    uint64_t z;
    x += UINT64_C(0x9E3779B97F4A7C15);
    z = (x ^ (x >> 30)) * UINT64_C(0xBF58476D1CE4E5B9);
    z = (z ^ (z >> 27)) * UINT64_C(0x94D049BB133111EB);
    return z ^ (z >> 31);
}

static uint64_t fx_noise_key(uint64_t seed, uint64_t k, uint64_t c) {
    return fx_splitmix64(fx_splitmix64(fx_splitmix64(seed) ^ k) ^ c);
}

/* n(seed, k, c): a standard normal number of step k, channel c */
static double fx_noise(uint64_t seed, uint64_t k, uint64_t c) {
    /* (x >> 11) < 2^53: exact as a double, and so is the product with 2^-53 */
    double u1 = (double)((fx_noise_key(seed, k, 2 * c) >> 11) + 1) * 0x1p-53;
    double u2 = (double)(fx_noise_key(seed, k, 2 * c + 1) >> 11) * 0x1p-53;
    return sqrt(-2.0 * log(u1)) * cos((2.0 * FX_PI) * u2);
}

/* The measurement at step k of n joints: q_m, dq_m from the true q, dq.
 *   noise:   q' = q + sigma_q n(seed, k, j), dq' = dq + sigma_dq n(seed, k, n + j)
 *            (a sigma of 0 leaves the value as it is, not q + 0 n);
 *   encoder: counts > 0: delta = 2 pi / counts, q_m = floor(q' / delta + 0.5) delta,
 *            dq_m = (q_m - q_m_prev) / h_prev for k >= 1, 0 at k = 0 (no previous count);
 *            dq (and its noise) unused; counts = 0: q_m = q', dq_m = dq'. */
static void fx_measure(int n, uint64_t seed, uint64_t k, double sigma_q, double sigma_dq,
                       long counts, const double* q, const double* dq,
                       const double* q_m_prev, double h_prev, double* q_m, double* dq_m) {
    int j;
    for (j = 0; j < n; j++) {
        double qn = q[j];
        if (sigma_q != 0.0) qn = qn + sigma_q * fx_noise(seed, k, (uint64_t)j);
        if (counts > 0) {
            double delta = (2.0 * FX_PI) / (double)counts;
            q_m[j] = floor(qn / delta + 0.5) * delta;
            dq_m[j] = k == 0 ? 0.0 : (q_m[j] - q_m_prev[j]) / h_prev;
        } else {
            double dqn = dq[j];
            if (sigma_dq != 0.0) dqn = dqn + sigma_dq * fx_noise(seed, k, (uint64_t)(n + j));
            q_m[j] = qn;
            dq_m[j] = dqn;
        }
    }
}

#endif
