from fxsmc.interrupt import quiet_interrupt

sm = snakemake  # noqa: F821
with quiet_interrupt(sm.rule):  # inside: an interrupt during the imports too
    from fxsmc.workflow_steps import simulate_batch_step
    # one job, several runs (workflows/rules/simulate.smk): each its recording, metrics, log
    simulate_batch_step(sm.params.runs, encoding=sm.params.encoding, fmus=sm.params.fmus)
