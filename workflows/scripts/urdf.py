from fxsmc.interrupt import quiet_interrupt

sm = snakemake  # noqa: F821
with quiet_interrupt(sm.rule):  # inside: an interrupt during the imports too
    from fxsmc.workflow_steps import urdf_step
    urdf_step(sm.output[0], sm.log[0])
