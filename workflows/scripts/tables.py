from reports.pipeline import tables_step

sm = snakemake  # noqa: F821
tables_step(list(sm.input.metrics), sm.params.runs, sm.output.csv, sm.output.md, sm.log[0])
