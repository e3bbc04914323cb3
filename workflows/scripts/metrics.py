from reports.pipeline import metrics_step

metrics_step(snakemake.input.mcap, snakemake.output.json, snakemake.log[0])  # noqa: F821
