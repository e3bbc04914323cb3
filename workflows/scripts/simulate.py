from fxsmc.interrupt import quiet_interrupt

sm = snakemake  # noqa: F821
with quiet_interrupt(sm.rule):  # inside: an interrupt during the imports too
    from fxsmc.workflow_steps import simulate_step
    # rule simulate writes the run's metrics beside it; rule system_master has no metrics output
    simulate_step(sm.params.scenario, sm.output.mcap, sm.log[0], fmu=sm.input.get("fmu"),
                  encoding=sm.params.encoding, metrics=sm.output.get("json"))
