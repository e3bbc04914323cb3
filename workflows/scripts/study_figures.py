from fxsmc.interrupt import quiet_interrupt

sm = snakemake  # noqa: F821
with quiet_interrupt(sm.rule):  # inside: an interrupt during the imports too
    from reports.pipeline import study_figures_step
    study_figures_step(sm.input.csv, sm.params.outdir, sm.log[0], config=sm.config)
