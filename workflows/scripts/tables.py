from fxsmc.interrupt import quiet_interrupt

sm = snakemake  # noqa: F821
with quiet_interrupt(sm.rule):  # inside: an interrupt during the imports too
    from reports.pipeline import tables_step
    tables_step(list(sm.input.metrics), sm.params.runs, sm.output.csv, sm.output.md, sm.log[0])
