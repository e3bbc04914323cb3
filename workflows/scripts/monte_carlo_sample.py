from fxsmc.monte_carlo_steps import monte_carlo_sample_step

sm = snakemake  # noqa: F821
monte_carlo_sample_step(sm.params.spec, sm.output.json, sm.log[0], fmu=sm.input.get("fmu"))
