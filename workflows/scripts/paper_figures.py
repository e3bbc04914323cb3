from fxsmc.interrupt import quiet_interrupt

sm = snakemake  # noqa: F821
with quiet_interrupt(sm.rule):  # inside: an interrupt during the imports too
    from reports.pipeline import paper_figures_step
    paper_figures_step(dict(sm.params.mcaps), sm.params.outdir, sm.log[0], config=sm.config)
