from reports.system_report import system_table_step

sm = snakemake  # noqa: F821
system_table_step(dict(sm.params.metrics), sm.output.csv, sm.output.md, sm.log[0])
