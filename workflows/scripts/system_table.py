from fxsmc.interrupt import quiet_interrupt

sm = snakemake  # noqa: F821
with quiet_interrupt(sm.rule):  # inside: an interrupt during the imports too
    from reports.system_report import system_table_step
    system_table_step(dict(sm.params.metrics), sm.output.csv, sm.output.md, sm.log[0])
