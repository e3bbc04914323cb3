from fxsmc.interrupt import quiet_interrupt

sm = snakemake  # noqa: F821
with quiet_interrupt(sm.rule):  # inside: an interrupt during the imports too
    from reports.pipeline import metrics_step
    metrics_step(sm.input.mcap, sm.output.json, sm.log[0])
