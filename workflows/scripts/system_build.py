from fxsmc.system_cli import system_build_step

sm = snakemake  # noqa: F821
system_build_step(sm.params.scenario, sm.params.outdir, sm.log[0], law_fmu=sm.input.fmu)
