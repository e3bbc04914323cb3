from fxsmc.interrupt import quiet_interrupt

sm = snakemake  # noqa: F821
with quiet_interrupt(sm.rule):  # inside: an interrupt during the imports too
    from fxsmc.system_cli import system_runs_step
    metrics = dict(zip(("fmu", "ssp", "ssp-jacobi"), sm.output.metrics, strict=True))
    system_runs_step(sm.input.ssp, sm.input.fmu, {"ssp": sm.output.ssp,
                     "ssp-jacobi": sm.output.jacobi}, metrics, sm.output.same, sm.log[0],
                     encoding=sm.params.encoding)
