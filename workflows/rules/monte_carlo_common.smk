# The Monte Carlo aggregation's file lists (its rules: monte_carlo_report.smk, which includes
# this file): the samples' parameter sets, the figures, and what the report reads.
from reports.monte_carlo import FIGURE_NAMES as MC_FIGURE_NAMES

if "mc_sample_files" not in globals():
    # the study's jobs are not part of this workflow: no samples, no aggregation rules

    def mc_sample_files():
        return []


def mc_sets():
    """The parameter sets of the samples (one figure per set; a law's overrides are in the
    sample folder's label and in the figure's title, not in its name)."""
    if not mc_sample_files():
        return []
    if globals().get("MC_STUDY") is not None:
        return sorted(MC_STUDY.params)
    # sample files without the study (a stand-in workflow): their folders, named by set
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

