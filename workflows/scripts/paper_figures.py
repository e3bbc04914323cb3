from reports.pipeline import paper_figures_step

sm = snakemake  # noqa: F821
paper_figures_step(dict(sm.params.mcaps), sm.params.outdir, sm.log[0], config=sm.config)
