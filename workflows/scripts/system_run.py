from fxsmc.interrupt import quiet_interrupt

sm = snakemake  # noqa: F821
with quiet_interrupt(sm.rule):  # inside: an interrupt during the imports too
    from fxsmc.system_cli import system_run_step
    system_run_step(sm.input.system, sm.params.schedule, sm.output.mcap, sm.log[0],
                    encoding=sm.params.encoding)
