from fxsmc.interrupt import quiet_interrupt

sm = snakemake  # noqa: F821
with quiet_interrupt(sm.rule):  # inside: an interrupt during the imports too
    from reports.monte_carlo_summary_steps import mc_table_step
    mc_table_step(list(sm.input.samples), sm.output.csv, sm.log[0])
