from fxsmc.workflow_steps import fmu_build_step

sm = snakemake  # noqa: F821
fmu_build_step(sm.wildcards.law, sm.input.urdf, sm.output[0], sm.log[0],
               fmi_version=int(sm.params.fmi_version))
