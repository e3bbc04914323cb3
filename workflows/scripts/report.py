from fxsmc.interrupt import quiet_interrupt

sm = snakemake  # noqa: F821
with quiet_interrupt(sm.rule):  # inside: an interrupt during the imports too
    from reports.pipeline import report_step
    report_step(sm.input.csv, sm.params.figures_dir, dict(sm.params.mcaps), dict(sm.params.config),
                sm.output[0], sm.log[0], any_run=(list(sm.input.runs) or [None])[0])
