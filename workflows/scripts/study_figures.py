from reports.steps import study_figures_step

sm = snakemake  # noqa: F821
study_figures_step(sm.input.csv, dict(sm.params.config), sm.params.outdir, sm.log[0])
