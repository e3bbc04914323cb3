from reports.clip import clip_step

sm = snakemake  # noqa: F821
clip_step(dict(sm.params.mcaps), sm.output[0], sm.log[0],
          clip_s=(sm.config.get("figures") or {}).get("clip_s"))
