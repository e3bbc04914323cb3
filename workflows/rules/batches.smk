# The runs' batches (their rules: simulate.smk, which includes this file): which runs
# share a job (the runs of one folder; the runs with implementation effects of one law, set
# and axis across their one-run folders), and each batch job's inputs and parameters.
import re

from cosim.labels import set_label

BATCH_RUNS = int(config.get("batch_runs", 12))


def batch_folder(key):
    """The batch group of a run: (law, its folder's label), except for a run with effects
    on (cosim.labels.effects_label: a label that is its set's label followed by '-<effect>
    <value>...', the implementation study's one-run folders paper-delay_steps1, ...), which
    joins the other effect runs of its law, set and axis: (law, '<set label>-effects-<axis>')
    (RunSpec.axes; a run on several axes, a centre with a study's own effects, is
    '-effects-centre'; one on none, a study's effects without axes, '-effects'), so that a
    changed value of one axis reruns that axis' runs only."""
    r = RUNS[key]
    law, params = key.split("/")[:2]
    base = set_label(r.scenario.params, r.scenario.param_overrides)
    if params != base and params.startswith(f"{base}-"):
        axes = sorted({axis for _, axis, _ in r.axes})
        suffix = "" if not axes else f"-{axes[0]}" if len(axes) == 1 else "-centre"
        return law, f"{base}-effects{suffix}"
    return law, params


def run_batches():
    """rule name -> the run keys ('<law>/<params>/<ic>/s<scale>') of one batch."""
    folders = {}
    for key in sorted(RUNS):
        folders.setdefault(batch_folder(key), []).append(key)
    batches = {}
    for (law, params), keys in folders.items():
        chunks = [keys[i:i + BATCH_RUNS] for i in range(0, len(keys), BATCH_RUNS)]
        for k, chunk in enumerate(chunks):
            name = re.sub(r"[^A-Za-z0-9]", "_", f"simulate_{law}_{params}")
            name += f"_{k}" if len(chunks) > 1 else ""
            while name in batches:  # two labels that differ only in punctuation
                name += "_"
            batches[name] = chunk
    return batches


def batch_runs_json(keys):
    """The batch job's params: each run's scenario and file paths (a changed scenario is a
    changed parameter: the batch reruns)."""
    runs = []
    for key in keys:
        path = RUNS[key].path(RES)
        runs.append({"scenario": RUNS[key].scenario.to_dict(), "mcap": str(path),
                     "metrics": str(path.with_name("metrics.json")),
                     "log": f"{RES}/logs/simulate/{key}.log"})
    return json.dumps(runs, sort_keys=True)


def batch_inputs(keys):
    """The robot, the code, and the validated FMU of every law the batch runs `via: fmu`."""
    plugin_code = sorted({f for k in keys for f in law_code(RUNS[k].law)})
    inputs = {"urdf": f"{RES}/robot/arm3.urdf",
              "code": code_of("simulate_batch") + plugin_code}
    for law in sorted({RUNS[k].law for k in keys if RUNS[k].scenario.via == "fmu"}):
        inputs[f"fmu_{law}"] = f"{RES}/fmus/{law}.fmu"
        inputs[f"validation_{law}"] = f"{RES}/fmus/{law}.validation.txt"
    return inputs
