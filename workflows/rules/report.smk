# From the per-run metrics and recordings to Table 4, the figures and the HTML report.


rule tables:
    input:
        metrics=all_metrics(),
        # table4.md's heading (reports.case_labels) reads each paper-case recording's scenario
        mcaps=[str(r.path(RES)) for r in RUNS.values() if "paper_case" in r.studies],
        code=code_of("tables"),
    output:
        csv=f"{RES}/tables/table4.csv",
        md=f"{RES}/tables/table4.md",
    params:
        runs=json.dumps({k: list(r.studies) for k, r in RUNS.items()}, sort_keys=True),
    conda:
        "../envs/fxsmc.yaml"
    log:
        f"{RES}/logs/tables.log",
    script:
        "../scripts/tables.py"


# Figures 3-8: one job per parameter set of the paper case, so that they render in parallel.
# Priority 2, as the paper case's runs: they and the clip (together the longest jobs after
# the runs) start as soon as those runs are done, beside the other runs, instead of after
# every run and sample (they were the last jobs of the default reproduction, the clip alone
# at the end on one core).
if set_mcaps("paper"):

    rule paper_figures:
        input:
            mcaps=list(set_mcaps("paper").values()),
            code=code_of("paper_figures"),
        output:
            report(
                set_figures("paper"),
                caption="../report/paper_figures.rst",
                category="Figures 3-8 (paper case)",
            ),
        params:
            mcaps=set_mcaps("paper"),
            outdir=lambda wildcards, output: os.path.dirname(output[0]),
            figures=config.get("figures") or {},  # dpi, clip_s: a change redraws
        priority: 2
        conda:
            "../envs/fxsmc.yaml"
        log:
            f"{RES}/logs/paper_figures.log",
        script:
            "../scripts/paper_figures.py"


if set_mcaps("equal-gain"):

    rule paper_figures_equal_gain:
        input:
            mcaps=list(set_mcaps("equal-gain").values()),
            code=code_of("paper_figures"),
        output:
            report(
                set_figures("equal-gain"),
                caption="../report/paper_figures.rst",
                category="Figures 3-8 (paper case)",
            ),
        params:
            mcaps=set_mcaps("equal-gain"),
            outdir=lambda wildcards, output: os.path.dirname(output[0]),
            figures=config.get("figures") or {},  # dpi, clip_s: a change redraws
        priority: 2
        conda:
            "../envs/fxsmc.yaml"
        log:
            f"{RES}/logs/paper_figures_equal-gain.log",
        script:
            "../scripts/paper_figures.py"


rule study_figures:
    input:
        csv=f"{RES}/tables/table4.csv",
        code=code_of("study_figures"),
    output:
        report(
            expand(f"{RES}/figures/{{name}}.{{ext}}",
                   name=["rmse_vs_scale", "settle_vs_ic", "beta_sensitivity"],
                   ext=["png", "svg"]),
            caption="../report/study_figures.rst",
            category="Studies beyond the paper",
        ),
    params:
        outdir=lambda wildcards, output: os.path.dirname(output[0]),
        figures=config.get("figures") or {},  # dpi, clip_s: a change redraws
    conda:
        "../envs/fxsmc.yaml"
    log:
        f"{RES}/logs/study_figures.log",
    script:
        "../scripts/study_figures.py"


rule report:
    input:
        csv=f"{RES}/tables/table4.csv",
        # the provenance (versions, commit, host) of one run, when there is no paper case
        runs=all_mcaps()[:1],
        figures=set_figures("paper") + set_figures("equal-gain"),
        studies=rules.study_figures.output,
        mcaps=list(paper_case_mcaps().values()),
        system=SYSTEM_TABLE,
        fmus=list(FMU_VALIDATIONS.values()),  # listed in the provenance (robot.smk)
        monte_carlo=mc_report_inputs(),
        implementation=IMPL_OUTPUTS,  # workflows/rules/implementation.smk
        code=code_of("report"),
    output:
        report(f"{RES}/report/report.html", caption="../report/report.rst",
               category="Report"),
    params:
        mcaps=paper_case_mcaps(),
        config=config,
        # <results>/figures/, also when the config draws no Figures 3-8 (no paper case)
        figures_dir=lambda wildcards, output: os.path.join(
            os.path.dirname(os.path.dirname(output[0])), "figures"),
    conda:
        "../envs/fxsmc.yaml"
    log:
        f"{RES}/logs/report.log",
    script:
        "../scripts/report.py"


# A short clip of the paper case (the arms of every registered law, from the recordings' /tf
# frames); priority 2 as the figures above.
if set_mcaps("paper"):

    rule paper_clip:
        input:
            mcaps=list(set_mcaps("paper").values()),
            code=code_of("paper_clip"),
        output:
            f"{RES}/figures/paper_arm.gif",
        params:
            mcaps=set_mcaps("paper"),
            figures=config.get("figures") or {},  # dpi, clip_s: a change redraws
        priority: 2
        conda:
            "../envs/fxsmc.yaml"
        log:
            f"{RES}/logs/paper_clip.log",
        script:
            "../scripts/paper_clip.py"
