from fxsmc.interrupt import quiet_interrupt

sm = snakemake  # noqa: F821
with quiet_interrupt(sm.rule):  # inside: an interrupt during the imports too
    from fxsmc.system_cli import system_build_step
    system_build_step(sm.params.scenario, sm.params.outdir, sm.log[0], law_fmu=sm.input.fmu)
