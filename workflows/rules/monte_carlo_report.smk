# The Monte Carlo study's aggregation (reports/monte_carlo*.py): from the per-sample JSON
# files (workflows/rules/monte_carlo.smk: mc_sample_files(), included before this file) to
# results/tables/monte_carlo.csv, its summary (.csv + .md) and the figures of each parameter
# set under results/figures/monte_carlo/; the report reads them through mc_report_inputs().


include: "monte_carlo_common.smk"


if mc_sample_files():

    rule mc_table:
        input:
            samples=mc_sample_files(),
            code=code_of("mc_table"),
        output:
            csv=f"{RES}/tables/monte_carlo.csv",
        conda:
            "../envs/fxsmc.yaml"
        log:
            f"{RES}/logs/mc_table.log",
        script:
            "../scripts/mc_table.py"

    rule mc_summary:
        input:
            csv=f"{RES}/tables/monte_carlo.csv",
            code=code_of("mc_summary"),
        output:
            csv=f"{RES}/tables/monte_carlo_summary.csv",
            md=f"{RES}/tables/monte_carlo_summary.md",
        conda:
            "../envs/fxsmc.yaml"
        log:
            f"{RES}/logs/mc_summary.log",
        script:
            "../scripts/mc_summary.py"

    rule mc_figures:
        input:
            csv=f"{RES}/tables/monte_carlo.csv",
            code=code_of("mc_figures"),
        output:
            report(mc_figure_files(), caption="../report/monte_carlo.rst",
                   category="Monte Carlo"),
        params:
            sets=mc_sets(),
            outdir=lambda wildcards, output: os.path.dirname(output[0]),
            figures=config.get("figures") or {},  # dpi, clip_s: a change redraws
        conda:
            "../envs/fxsmc.yaml"
        log:
            f"{RES}/logs/mc_figures.log",
        script:
            "../scripts/mc_figures.py"
