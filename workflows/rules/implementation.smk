# The `implementation` study read back (reports/implementation*.py): its runs are ordinary
# runs of the simulate rule (workflows/rules/simulate.smk); this rule makes its table
# (results/tables/implementation.csv, .md; the d = 1 run against the centre in
# implementation_delay.csv) and one figure per axis, results/figures/implementation_<axis>;
# the report reads them through IMPL_OUTPUTS.
# With the fmi_system study (system.smk, included before this file), the Jacobi master's run
# is on the reference plant: the study's d = 1 run is run there too, beside it
# (results/system/<law>/<set>/master-delay_steps1.mcap, rule implementation_reference_delay),
# so that implementation_delay.csv compares Jacobi, d = 1 and d = 0 (system_master's run)
# on one plant (cosim.implementation.reference_delay_cases).

from cosim.implementation import reference_delay_cases, study_rows

IMPL_ROWS = study_rows(RUNS, RES)
IMPL_REFERENCE = reference_delay_cases(RUNS, RES, system_study=SYSTEM_STUDY)
IMPL_REFERENCE_RUNS = {case: c["scenario"] for case, c in IMPL_REFERENCE.items()
                       if c["scenario"] is not None}
IMPL_AXES = list(dict.fromkeys(r["axis"] for r in IMPL_ROWS))
IMPL_FIGURES = expand(f"{RES}/figures/implementation_{{axis}}.{{ext}}", axis=IMPL_AXES,
                      ext=["png", "svg"])
IMPL_TABLES = dict(csv=f"{RES}/tables/implementation.csv",
                   md=f"{RES}/tables/implementation.md",
                   delay=f"{RES}/tables/implementation_delay.csv")
IMPL_OUTPUTS = list(IMPL_TABLES.values()) + IMPL_FIGURES if IMPL_ROWS else []

if IMPL_REFERENCE_RUNS:
    # our master with d = 1 on the plant model of the Jacobi run: every case in one job (one
    # process, as a batch of simulate.smk: each file what the run makes alone; a 20 s run on
    # the RK4 reference plant costs ~16 s, a job's start ~1.6 s). A change of one case, or of
    # one law's FMU, reruns the four cases (~1 CPU min).
    _REF_LAWS = sorted({s["law"] for s in IMPL_REFERENCE_RUNS.values()})
    _REF_FILES = {case: f"{RES}/system/{case}/master-delay_steps1" for case in IMPL_REFERENCE_RUNS}

    rule implementation_reference_delay:
        input:
            urdf=f"{RES}/robot/arm3.urdf",
            # and a plug-in law's own files (common.smk's law_code)
            code=code_of("simulate_batch") + sorted({f for law in _REF_LAWS
                                                     for f in law_code(law)}),
            **{f"fmu_{law}": f"{RES}/fmus/{law}.fmu" for law in _REF_LAWS},
            **{f"validation_{law}": f"{RES}/fmus/{law}.validation.txt" for law in _REF_LAWS},
        output:
            [f"{stem}.mcap" for stem in _REF_FILES.values()]
            + [f"{stem}.metrics.json" for stem in _REF_FILES.values()],
        params:
            runs=json.dumps([{"scenario": IMPL_REFERENCE_RUNS[case], "mcap": f"{stem}.mcap",
                              "metrics": f"{stem}.metrics.json",
                              "log": f"{RES}/logs/system/{case}/master-delay_steps1.log"}
                             for case, stem in _REF_FILES.items()], sort_keys=True),
            fmus={law: f"{RES}/fmus/{law}.fmu" for law in _REF_LAWS},
            encoding=config.get("recording", {}).get("encoding", "ros1"),
        conda:
            "../envs/fxsmc.yaml"
        log:
            [f"{RES}/logs/system/{case}/master-delay_steps1.log" for case in _REF_FILES],
        resources:
            runtime=5 + 2 * len(_REF_FILES),  # minutes on a cluster node
        threads: 1
        script:
            "../scripts/simulate_batch.py"


if IMPL_ROWS:

    rule implementation_figures:
        input:
            metrics=list(dict.fromkeys(r["metrics"] for r in IMPL_ROWS)),
            # d = 0, d = 1 and the Jacobi run on the reference plant, per case
            reference=[c[k] for c in IMPL_REFERENCE.values() for k in ("d0", "d1", "jacobi")],
            code=code_of("implementation"),
        output:
            **IMPL_TABLES,
            figures=report(IMPL_FIGURES, caption="../report/implementation.rst",
                           category="Beyond the paper: sampling, delay, noise and encoder"),
        params:
            rows=json.dumps(IMPL_ROWS, sort_keys=True),
            reference=json.dumps({case: {k: v for k, v in c.items() if k != "scenario"}
                                  for case, c in IMPL_REFERENCE.items()}, sort_keys=True),
            outdir=lambda wc, output: os.path.dirname(output.figures[0]),
            figures=config.get("figures") or {},  # dpi, clip_s: a change redraws
        conda:
            "../envs/fxsmc.yaml"
        log:
            f"{RES}/logs/implementation.log",
        script:
            "../scripts/implementation.py"
