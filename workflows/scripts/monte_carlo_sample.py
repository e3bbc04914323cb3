from fxsmc.interrupt import quiet_interrupt

sm = snakemake  # noqa: F821
with quiet_interrupt(sm.rule):  # inside: an interrupt during the imports too
    from fxsmc.monte_carlo_sample_step import monte_carlo_sample_step
    monte_carlo_sample_step(sm.params.spec, sm.output.json, sm.log[0], fmu=sm.input.get("fmu"))
