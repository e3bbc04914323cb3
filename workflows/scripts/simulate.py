from cosim.steps import simulate_step

simulate_step(snakemake.params.scenario, snakemake.output.mcap, snakemake.log[0])  # noqa: F821
