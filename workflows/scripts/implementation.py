from fxsmc.interrupt import quiet_interrupt

sm = snakemake  # noqa: F821
with quiet_interrupt(sm.rule):  # inside: an interrupt during the imports too
    from reports.implementation_steps import implementation_step
    implementation_step(sm.params.rows, sm.output.csv, sm.output.md, sm.output.delay,
                        sm.params.outdir, sm.log[0], config=sm.config,
                        reference=sm.params.reference)
