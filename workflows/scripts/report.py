from reports.pipeline import report_step

sm = snakemake  # noqa: F821
report_step(sm.input.csv, sm.params.figures_dir, dict(sm.params.mcaps), dict(sm.params.config),
            sm.output[0], sm.log[0], any_run=(list(sm.params.any_run) or [None])[0])
