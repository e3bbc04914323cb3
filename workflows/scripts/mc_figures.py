from fxsmc.interrupt import quiet_interrupt

sm = snakemake  # noqa: F821
with quiet_interrupt(sm.rule):  # inside: an interrupt during the imports too
    from reports.monte_carlo_summary_steps import mc_figures_step
    mc_figures_step(sm.input.csv, list(sm.params.sets), sm.params.outdir, sm.log[0],
                    config=sm.config)
