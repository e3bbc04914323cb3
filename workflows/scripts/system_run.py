from fxsmc.system_cli import system_run_step

sm = snakemake  # noqa: F821
system_run_step(sm.input.system, sm.params.schedule, sm.output.mcap, sm.log[0],
                encoding=sm.params.encoding)
