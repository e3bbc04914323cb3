from fxsmc.interrupt import quiet_interrupt

sm = snakemake  # noqa: F821
with quiet_interrupt(sm.rule):  # inside: an interrupt during the imports too
    from fxsmc.workflow_steps import fmu_build_step
    fmu_build_step(sm.wildcards.law, sm.input.urdf, sm.output[0], sm.log[0],
                   fmi_version=int(sm.params.fmi_version))
