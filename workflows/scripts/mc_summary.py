from reports.monte_carlo_steps import mc_summary_step

sm = snakemake  # noqa: F821
mc_summary_step(sm.input.csv, sm.output.csv, sm.output.md, sm.log[0])
