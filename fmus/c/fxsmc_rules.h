/* fxsmc_rules.h - the parameter rules of controllers/params.py, one C function per kind.
 *
 * The generated model file calls these once per `Rule` of the law's parameter dataclass
 * (the calls are generated from the Rule objects, so the set of checks cannot drift from
 * the Python one). Each function formats the same message as `controllers.params.violations`
 * (Python's "{x:g}" is C's "%g"), passes it to `report` and returns 1 if the rule is
 * violated. `suffix` is appended to the message; it names the FMU variable where the
 * Python field name differs from it (FxNTSMC's q, the FMU's q_exp).
 */
#ifndef FXSMC_RULES_H
#define FXSMC_RULES_H

#include <math.h>
#include <stdio.h>

/* level: how the glue logs and what the call returns */
#define FX_REPORT_WARNING 0
#define FX_REPORT_ERROR 1
#define FX_REPORT_DISCARD 2
typedef void (*fx_report_fn)(void* ctx, int level, const char* message);

#define FX_MSG_LEN 512

/* Python's repr of a non-finite float, so "must be finite, got nan" reads the same. */
static inline const char* fx_nonfinite_text(double x) {
    if (isnan(x)) return "nan";
    return x > 0 ? "inf" : "-inf";
}

static inline int
fx_rule_finite(fx_report_fn report, void* ctx, const char* law, const char* field,
               double x, const char* suffix) {
    char msg[FX_MSG_LEN];
    if (isfinite(x)) return 0;
    snprintf(msg, sizeof msg, "%s.%s must be finite, got %s%s", law, field, fx_nonfinite_text(x),
             suffix);
    report(ctx, 1, msg);
    return 1;
}

static inline int
fx_violation(fx_report_fn report, void* ctx, const char* law, const char* label,
             double x, const char* text, const char* suffix) {
    char msg[FX_MSG_LEN];
    snprintf(msg, sizeof msg, "%s.%s = %g violates the rule: %s%s", law, label, x, text, suffix);
    report(ctx, 1, msg);
    return 1;
}

static inline int
fx_rule_positive(fx_report_fn report, void* ctx, const char* law, const char* label,
                 double x, const char* text, const char* suffix) {
    return x > 0.0 ? 0 : fx_violation(report, ctx, law, label, x, text, suffix);
}

static inline int
fx_rule_greater(fx_report_fn report, void* ctx, const char* law, const char* label,
                double x, double lo, const char* text, const char* suffix) {
    return x > lo ? 0 : fx_violation(report, ctx, law, label, x, text, suffix);
}

static inline int
fx_rule_interval(fx_report_fn report, void* ctx, const char* law, const char* label,
                 double x, double lo, double hi, const char* text,
                 const char* suffix) {
    return (lo < x && x < hi) ? 0 : fx_violation(report, ctx, law, label, x, text, suffix);
}

static inline int
fx_rule_scale(fx_report_fn report, void* ctx, const char* law, const char* label,
              double x, const char* text, const char* suffix) {
    return (0.0 <= x && x < 1.0) ? 0 : fx_violation(report, ctx, law, label, x, text, suffix);
}

/* a positive odd integer: x > 0, integral, x mod 2 = 1 (fmod is exact) */
static inline int
fx_rule_odd(fx_report_fn report, void* ctx, const char* law, const char* label,
            double x, const char* text, const char* suffix) {
    int ok = x > 0.0 && x == floor(x) && fmod(x, 2.0) == 1.0;
    return ok ? 0 : fx_violation(report, ctx, law, label, x, text, suffix);
}

static inline int
fx_rule_ratio(fx_report_fn report, void* ctx, const char* law, const char* num_name,
              const char* den_name, double num, double den, double lo, double hi,
              const char* text, const char* suffix) {
    char msg[FX_MSG_LEN];
    double ratio = den != 0.0 ? num / den : INFINITY;
    if (lo < ratio && ratio < hi) return 0;
    snprintf(msg, sizeof msg, "%s.%s/%s = %g/%g violates the rule: %s%s", law, num_name,
             den_name, num, den, text, suffix);
    report(ctx, 1, msg);
    return 1;
}

static inline int
fx_rule_at_least(fx_report_fn report, void* ctx, const char* law, const char* label,
                 double x, double lo, const char* text, const char* suffix) {
    return x >= lo ? 0 : fx_violation(report, ctx, law, label, x, text, suffix);
}

/* an integer in [lo, hi] (an Integer variable is an exact double in the glue) */
static inline int
fx_rule_integer(fx_report_fn report, void* ctx, const char* law, const char* label,
                double x, double lo, double hi, const char* text, const char* suffix) {
    int ok = x == floor(x) && lo <= x && x <= hi;
    return ok ? 0 : fx_violation(report, ctx, law, label, x, text, suffix);
}

/* Eq. 28, as controllers.params.eq28_holds (same operations, same order). */
static inline int
fx_eq28_holds(double kappa1, double kappa2, double lam) {
    if (kappa1 <= 0.0) return 0;
    if (kappa1 <= 2.0 * sqrt(lam))
        return kappa2 > pow(kappa1, 2.0) / 4.0 + 4.0 * pow(lam, 2.0) / pow(kappa1, 2.0);
    return kappa2 > 2.0 * lam;
}

/* a warning, not an error: returns 1 if the pair lies outside the set of Eq. 28 */
static inline int
fx_rule_eq28(fx_report_fn report, void* ctx, const char* law, const char* label1,
             const char* label2, double kappa1, double kappa2, double lam,
             const char* text, const char* suffix) {
    char msg[FX_MSG_LEN];
    /* as Python: lambda's own rule (positive) reports lambda <= 0; Eq. 28 needs lambda > 0 */
    if (!(lam > 0.0)) return 0;
    if (fx_eq28_holds(kappa1, kappa2, lam)) return 0;
    snprintf(msg, sizeof msg,
             "%s: (%s, %s) = (%g, %g) lies outside the set of Eq. 28 for lambda = %g (%s); "
             "the observer's fixed-time convergence is not guaranteed%s",
             law, label1, label2, kappa1, kappa2, lam, text, suffix);
    report(ctx, 0, msg);
    return 1;
}

#endif
