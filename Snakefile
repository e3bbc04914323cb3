# fxsmc: reproduce the FxNTSMC + FxDO paper and the studies beyond it.
#   snakemake --cores all                                          # the default sweep
#   snakemake --cores 2 --configfile workflows/smoke.yaml          # two short runs (CI)
# The rules live in workflows/rules/; this file includes them and names the default target
# (Snakemake takes the default target only from the main Snakefile).

include: "workflows/rules/common.smk"
include: "workflows/rules/monte_carlo.smk"
include: "workflows/rules/robot.smk"
include: "workflows/rules/simulate.smk"
include: "workflows/rules/system.smk"
include: "workflows/rules/implementation.smk"
# after the Monte Carlo study's jobs (monte_carlo.smk: mc_sample_files()), before the report
include: "workflows/rules/monte_carlo_report.smk"
include: "workflows/rules/report.smk"


rule all:
    input:
        # Table 4 and the report read the runs: none when the config runs only the Monte
        # Carlo study (e.g. --config only_studies=monte_carlo; its own tables and figures
        # are then the results)
        [f"{RES}/report/report.html", f"{RES}/tables/table4.csv", f"{RES}/tables/table4.md"]
        if RUNS else mc_report_inputs(),
        # every law's FMU as FMI 2.0 and FMI 3.0, validated (workflows/rules/robot.smk)
        list(FMU_VALIDATIONS.values()),
        # the clip of the paper case (reports/clip.py), where the paper set was run
        [f"{RES}/figures/paper_arm.gif"] if set_mcaps("paper") else [],
        # the Monte Carlo study's samples (workflows/rules/monte_carlo.smk), when configured
        mc_sample_files(),
