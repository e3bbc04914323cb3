from reports.pipeline import study_figures_step

sm = snakemake  # noqa: F821
study_figures_step(sm.input.csv, sm.params.outdir, sm.log[0], config=sm.config)
