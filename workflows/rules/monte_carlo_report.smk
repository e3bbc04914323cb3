# The Monte Carlo study's aggregation (reports/monte_carlo*.py): from the per-sample JSON
# files (workflows/rules/monte_carlo.smk: mc_sample_files()) to results/tables/monte_carlo.csv,
# its summary (.csv + .md) and the figures of each parameter set under
# results/figures/monte_carlo/; the report reads them through mc_report_inputs().
from reports.monte_carlo import FIGURE_NAMES as MC_FIGURE_NAMES

if "mc_sample_files" not in globals():
    # the study's jobs are not part of this workflow: no samples, no rules below

    def mc_sample_files():
        return []


def mc_sets():
    """The parameter sets of the samples (.../monte_carlo/<law>/<params>/sample<i>.json)."""
    return sorted({os.path.basename(os.path.dirname(p)) for p in mc_sample_files()})


def mc_figure_files():
    return expand(f"{RES}/figures/monte_carlo/{{name}}_{{pset}}.{{ext}}",
                  name=MC_FIGURE_NAMES, pset=mc_sets(), ext=["png", "svg"])


def mc_report_inputs():
    """What the report reads of the study: nothing when the study is absent."""
    if not mc_sample_files():
        return []
    return [f"{RES}/tables/monte_carlo_summary.csv", f"{RES}/tables/monte_carlo_summary.md",
            *mc_figure_files()]


if mc_sample_files():

    rule mc_table:
        input:
            samples=mc_sample_files(),
            code=code_of("mc_table"),
        output:
            csv=f"{RES}/tables/monte_carlo.csv",
        conda:
            "../envs/fxsmc.yaml"
        log:
            f"{RES}/logs/mc_table.log",
        script:
            "../scripts/mc_table.py"

    rule mc_summary:
        input:
            csv=f"{RES}/tables/monte_carlo.csv",
            code=code_of("mc_summary"),
        output:
            csv=f"{RES}/tables/monte_carlo_summary.csv",
            md=f"{RES}/tables/monte_carlo_summary.md",
        conda:
            "../envs/fxsmc.yaml"
        log:
            f"{RES}/logs/mc_summary.log",
        script:
            "../scripts/mc_summary.py"

    rule mc_figures:
        input:
            csv=f"{RES}/tables/monte_carlo.csv",
            code=code_of("mc_figures"),
        output:
            report(mc_figure_files(), caption="../report/monte_carlo.rst",
                   category="Monte Carlo"),
        params:
            sets=mc_sets(),
            outdir=f"{RES}/figures/monte_carlo",
        conda:
            "../envs/fxsmc.yaml"
        log:
            f"{RES}/logs/mc_figures.log",
        script:
            "../scripts/mc_figures.py"
