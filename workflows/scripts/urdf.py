from fxsmc.workflow_steps import urdf_step

urdf_step(snakemake.output[0], snakemake.log[0])  # noqa: F821
