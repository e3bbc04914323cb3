from reports.monte_carlo_steps import mc_table_step

sm = snakemake  # noqa: F821
mc_table_step(list(sm.input.samples), sm.output.csv, sm.log[0])
