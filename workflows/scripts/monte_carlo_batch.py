from fxsmc.interrupt import quiet_interrupt

sm = snakemake  # noqa: F821
with quiet_interrupt(sm.rule):  # inside: an interrupt during the imports too
    from fxsmc.monte_carlo_sample_step import monte_carlo_batch_step
    # ten samples of one law and set (workflows/rules/simulate.smk), each its file and log
    monte_carlo_batch_step(sm.params.specs, list(sm.output), list(sm.log),
                           fmu=sm.input.get("fmu"))
