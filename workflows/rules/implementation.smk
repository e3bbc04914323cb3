# The `implementation` study read back (reports/implementation*.py): its runs are ordinary
# runs of the simulate rule (workflows/rules/simulate.smk); this rule makes its table
# (results/tables/implementation.csv, .md; the d = 1 run against the centre in
# implementation_delay.csv) and one figure per axis, results/figures/implementation_<axis>;
# the report reads them through IMPL_OUTPUTS.

from cosim.implementation import study_rows

IMPL_ROWS = study_rows(RUNS, RES)
IMPL_AXES = list(dict.fromkeys(r["axis"] for r in IMPL_ROWS))
IMPL_FIGURES = expand(f"{RES}/figures/implementation_{{axis}}.{{ext}}", axis=IMPL_AXES,
                      ext=["png", "svg"])
IMPL_TABLES = dict(csv=f"{RES}/tables/implementation.csv",
                   md=f"{RES}/tables/implementation.md",
                   delay=f"{RES}/tables/implementation_delay.csv")
IMPL_OUTPUTS = list(IMPL_TABLES.values()) + IMPL_FIGURES if IMPL_ROWS else []

if IMPL_ROWS:

    rule implementation_figures:
        input:
            metrics=list(dict.fromkeys(r["metrics"] for r in IMPL_ROWS)),
            code=code_of("implementation"),
        output:
            **IMPL_TABLES,
            figures=report(IMPL_FIGURES, caption="../report/implementation.rst",
                           category="Beyond the paper: sampling, delay, noise and encoder"),
        params:
            rows=json.dumps(IMPL_ROWS, sort_keys=True),
            outdir=f"{RES}/figures",
            figures=config.get("figures") or {},  # dpi, clip_s: a change redraws
        conda:
            "../envs/fxsmc.yaml"
        log:
            f"{RES}/logs/implementation.log",
        script:
            "../scripts/implementation.py"
