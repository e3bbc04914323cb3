from fxsmc.workflow_steps import simulate_step

sm = snakemake  # noqa: F821
# rule simulate writes the run's metrics beside it; rule system_master has no metrics output
simulate_step(sm.params.scenario, sm.output.mcap, sm.log[0], fmu=sm.input.get("fmu"),
              encoding=sm.params.encoding, metrics=sm.output.get("json"))
