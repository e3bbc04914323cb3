# The Monte Carlo study (studies.monte_carlo, cosim/monte_carlo.py): the study, its sample
# files and the inputs of its jobs; the jobs themselves (rule monte_carlo_sample, one per law,
# parameter set and sample i) are in simulate.smk. Each simulates the sampled robot without a
# recording and writes its draws and metrics to
# results/monte_carlo/<law>/<label>/sample<i:05d>.json (fxsmc/monte_carlo_sample_step.py; <label>:
# the set, plus the law's overrides under gains: when they change it, e.g. paper-K26). A job's
# params hold everything its sample depends on but not the number of samples: adding samples
# runs only the new ones. The study was checked with the rest of the config
# (cosim.sweep.check_config) before any job. Included before the rules that use it.
from cosim.monte_carlo import study_from_config
from reports.metrics import TABLE4_WINDOW_S

MC_STUDY = study_from_config(config)  # None when the config has no Monte Carlo study

if MC_STUDY is not None:
    # the metrics need two recorded steps in the window; the last is at duration - step
    _mc_duration = float(MC_STUDY.defaults.get("duration_s", 20.0))
    _mc_step = float(MC_STUDY.defaults.get("step_s", 1e-3))
    if _mc_duration < TABLE4_WINDOW_S[0] + 2 * _mc_step - 1e-9:
        print(f"{_config_source()}: studies.monte_carlo.duration_s: {_mc_duration:g} s is "
              f"too short: the metrics window starts at {TABLE4_WINDOW_S[0]:g} s and needs two "
              f"steps of {_mc_step:g} s after it (at least {TABLE4_WINDOW_S[0] + 2 * _mc_step:g} "
              "s)", file=sys.stderr)
        raise SystemExit(1)


def mc_sample_files():
    """Every sample file of the configured study (none without the study)."""
    if MC_STUDY is None:
        return []
    return [str(p) for p in MC_STUDY.sample_files(RES)]


def mc_fmu_inputs(wc):
    """For `via: fmu`, the law's validated FMU (built from the nominal URDF)."""
    inputs = {"law_code": law_code(wc.law)}  # a plug-in law's own files (common.smk)
    if MC_STUDY.defaults.get("via", "fmu") == "fmu":
        inputs["fmu"] = f"{RES}/fmus/{wc.law}.fmu"
        inputs["validation"] = f"{RES}/fmus/{wc.law}.validation.txt"
    return inputs
