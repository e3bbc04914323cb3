from fxsmc.workflow_steps import simulate_step

sm = snakemake  # noqa: F821
simulate_step(sm.params.scenario, sm.output.mcap, sm.log[0], fmu=sm.input.get("fmu"),
              encoding=sm.params.encoding, metrics=sm.output.json)
