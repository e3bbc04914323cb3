from reports.monte_carlo_steps import mc_figures_step

sm = snakemake  # noqa: F821
mc_figures_step(sm.input.csv, list(sm.params.sets), sm.params.outdir, sm.log[0], config=sm.config)
