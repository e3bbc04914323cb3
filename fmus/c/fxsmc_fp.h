/* fxsmc_fp.h - keep the compiler from contracting a*b + c into a fused multiply-add.
 *
 * The FMU must reproduce CasADi's own evaluation of the law to the last bit (its parity
 * target is 1e-12 relative over a 20 s closed loop, where one rounding difference in a
 * sign() argument grows). An FMA rounds once where CasADi's virtual machine rounds twice,
 * so contraction is switched off here as well as by the build flags: this header keeps
 * the sources right when they are rebuilt elsewhere (`fmpy compile`, another CMake
 * project) on a platform whose compiler contracts by default (GCC on aarch64, or with
 * -march=haswell and later). Include it first in the translation unit.
 */
#ifndef FXSMC_FP_H
#define FXSMC_FP_H

#if defined(__clang__)
#pragma STDC FP_CONTRACT OFF
#elif defined(__GNUC__)
#pragma GCC optimize ("fp-contract=off")
#elif defined(_MSC_VER)
#pragma fp_contract (off)
#endif

#endif
