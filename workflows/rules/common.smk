# Configuration, its validation, and the table of runs every other rule draws from.
import json
import os
import sys

from snakemake.utils import validate

from cosim.sweep import SweepError, check_config, workflow_config

ROOT = os.path.dirname(os.path.abspath(workflow.main_snakefile))
DEFAULT_CONFIGFILE = os.path.join(ROOT, "workflows", "config.yaml")
SCHEMA = os.path.join(ROOT, "workflows", "config.schema.yaml")

# Which config (as the header of workflows/config.yaml says): the default
# sweep, or instead the --configfile(s), merged in order (a --configfile replaces the
# default, so the smoke config does not inherit the default studies); then --config
# KEY=VALUE merged over that, typed per the schema. (Snakemake's own merge keeps the
# default under a --configfile, drops it under --config alone, and leaves nested --config
# values as strings.)
if not workflow.config_settings.configfiles:

    configfile: DEFAULT_CONFIGFILE


def _shown(path):
    """A path as the user would type it: relative when under the working directory."""
    path, here = os.path.abspath(path), os.getcwd()
    return os.path.relpath(path, here) if path.startswith(here + os.sep) else path


def _config_source():
    names = [_shown(f) for f in workflow.config_settings.configfiles or [DEFAULT_CONFIGFILE]]
    return " + ".join(names + (["--config"] if workflow.config_settings.config else []))


# Every problem at once (schema, then the typed scenarios), before any job starts, one line
# each naming the config and the key, and no traceback; then Snakemake's own validation of
# the same schema.
try:
    _config = workflow_config(DEFAULT_CONFIGFILE, workflow.config_settings.configfiles,
                              dict(workflow.config_settings.config), SCHEMA)
    RUNS = check_config(_config, SCHEMA)
except (SweepError, OSError, ValueError) as exc:
    problems = exc.problems if isinstance(exc, SweepError) else [str(exc).splitlines()[0]]
    for problem in problems:
        print(f"{_config_source()}: {problem}", file=sys.stderr)
    raise SystemExit(1)
config.clear()
config.update(_config)
validate(config, schema=SCHEMA)

RES = config["results"]
LAWS_RUN = sorted({r.law for r in RUNS.values()})


def run_key(wc):
    return f"{wc.law}/{wc.params}/{wc.ic}/s{wc.scale}"


def law_code(law):
    """The files of a law registered from outside the project (a plug-in: the module of its
    build() and of its parameter class), so that editing it reruns the jobs that build or
    run that law only; none for the project's laws, whose code code_of() already holds."""
    import importlib.util

    from controllers.params import PARAM_CLASSES

    cls = PARAM_CLASSES.get(law)
    files = set()
    for module in (cls.module, cls.__module__) if cls else ():
        spec = importlib.util.find_spec(module)
        origin = os.path.abspath(spec.origin) if spec and spec.origin else ""
        if origin.endswith(".py") and not origin.startswith(ROOT + os.sep):
            files.add(_shown(origin))
    return sorted(files)


def all_mcaps():
    return [str(r.path(RES)) for r in RUNS.values()]


def all_metrics():
    return [str(r.path(RES).with_name("metrics.json")) for r in RUNS.values()]


def paper_case_mcaps():
    """'<law>/<set>' -> recording, for the runs of the paper_case study."""
    out = {}
    for r in RUNS.values():
        if "paper_case" in r.studies:
            out[f"{r.law}/{r.scenario.params}"] = str(r.path(RES))
    return out


wildcard_constraints:
    law="[A-Za-z0-9]+",
    # a run label with effects on has underscores (cosim.labels.effects_label: paper-delay_steps1)
    params="[A-Za-z0-9._+-]+",
    ic="[A-Za-z0-9.+-]+",
    scale="[0-9.e+-]+",



def paper_figure_names():
    """Figures 3-8 for the paper set; 5-8 again for equal-gain when the config runs it."""
    sets = {key.split("/")[1] for key in paper_case_mcaps()}
    names = []
    if "paper" in sets:
        names += ["fig3", "fig4", "fig5", "fig6", "fig7", "fig8"]
    if "equal-gain" in sets:
        names += ["fig5_equal-gain", "fig6_equal-gain", "fig7_equal-gain", "fig8_equal-gain"]
    return names


def set_mcaps(pset):
    """The paper-case recordings of one parameter set ('<law>/<set>' -> path)."""
    return {k: v for k, v in paper_case_mcaps().items() if k.split("/")[1] == pset}


def set_figures(pset):
    """The figure files of one parameter set (Figures 3-8 for paper, 5-8 for equal-gain)."""
    names = [n for n in paper_figure_names() if n.endswith("_equal-gain") == (pset != "paper")]
    return expand(f"{RES}/figures/{{name}}.{{ext}}", name=names, ext=["png", "svg"])


def _code_index():
    """The project's packages, parsed once per load (workflows/code_inputs.py)."""
    import importlib.util

    path = os.path.join(ROOT, "workflows", "code_inputs.py")
    spec = importlib.util.spec_from_file_location("fxsmc_workflow_code_inputs", path)
    loaded = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(loaded)
    return loaded.CodeIndex(ROOT)


CODE_INDEX = _code_index()


def code_of(script):
    """The project files that workflows/scripts/<script>.py runs, as the code input of the
    job that runs it: editing one reruns the job (Snakemake's own code trigger sees only
    the script). Derived from the imports by workflows/code_inputs.py; tests check that
    each job asks for the script it runs."""
    files = CODE_INDEX.script_code(os.path.join(ROOT, "workflows", "scripts", f"{script}.py"))
    # relative to the working directory when inside it: a checkout moved with its results
    # keeps the same input set (a changed set reruns the rule)
    return [_shown(f) for f in files]
