from fxsmc.interrupt import quiet_interrupt

sm = snakemake  # noqa: F821
with quiet_interrupt(sm.rule):  # inside: an interrupt during the imports too
    from reports.clip import clip_step
    clip_step(dict(sm.params.mcaps), sm.output[0], sm.log[0],
              clip_s=(sm.config.get("figures") or {}).get("clip_s"))
