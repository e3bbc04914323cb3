from fxsmc.workflow_steps import fmu_validate_step

sm = snakemake  # noqa: F821
fmu_validate_step(sm.input.fmu, sm.output[0], sm.log[0])
