from fxsmc.interrupt import quiet_interrupt

sm = snakemake  # noqa: F821
with quiet_interrupt(sm.rule):  # inside: an interrupt during the imports too
    from reports.monte_carlo_summary_steps import mc_summary_step
    mc_summary_step(sm.input.csv, sm.output.csv, sm.output.md, sm.log[0])
