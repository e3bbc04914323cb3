# The runs, in batches: one job per batch of runs (one Python process: Snakemake's start,
# the imports and the first calls paid once per batch, not once per run), each run with its
# own outputs and log: results/runs/<law>/<params>/<ic>/s<scale>/run.mcap, the metrics.json
# beside it (computed from memory, equal bit for bit to `fxsmc metrics` of the recording)
# and results/logs/simulate/<law>/<params>/<ic>/s<scale>.log; each file byte for byte what
# the run makes alone (tests/test_batches.py). A batch is the runs of one folder
# results/runs/<law>/<params>/ (one law, one parameter set with its overrides), at most
# `batch_runs` of them (config, default 12) in the order of their keys (batches.smk); its
# rule is simulate_<law>_<params> (and _<k> when a folder holds more). Runs with
# implementation effects on (cosim/implementation.py: one run per folder <set>-<effects>,
# e.g. paper-delay_steps1) are batched across those folders, per law, set and axis: rule
# simulate_<law>_<set>_effects_<axis> (the default study's 48 runs in 16 jobs of 3, not 48;
# a changed value of one axis reruns that axis' batches, not the other axes' nor the
# centres: tests/test_batches.py). A changed or missing run reruns its batch only; a run added to (or removed from) a batch of more than
# `batch_runs` runs shifts the chunks after it, whose runs then rerun too (same files);
# changing `batch_runs` reruns every batch.
# And the Monte Carlo samples (workflows/rules/monte_carlo.smk): ten per job, the sampled
# robot simulated in memory, no recording.
include: "batches.smk"


RUN_BATCHES = run_batches()

for _name, _keys in RUN_BATCHES.items():

    rule:
        name:
            _name
        input:
            **batch_inputs(_keys),
        output:
            [str(RUNS[k].path(RES)) for k in _keys]
            + [str(RUNS[k].path(RES).with_name("metrics.json")) for k in _keys],
        params:
            runs=batch_runs_json(_keys),
            fmus={RUNS[k].law: f"{RES}/fmus/{RUNS[k].law}.fmu" for k in _keys
                  if RUNS[k].scenario.via == "fmu"},
            encoding=config.get("recording", {}).get("encoding", "ros1"),
        conda:
            "../envs/fxsmc.yaml"
        log:
            [f"{RES}/logs/simulate/{k}.log" for k in _keys],
        # the paper case first: its figures and clip, the longest jobs after the runs, then
        # overlap the other batches and the samples
        priority: 2 if any("paper_case" in RUNS[k].studies for k in _keys) else 1
        resources:
            runtime=15 + 2 * len(_keys),  # minutes on a cluster node (a 20 s run ~1 min)
        threads: 1
        script:
            "../scripts/simulate_batch.py"


if MC_STUDY is not None:
    # Samples in blocks of ten by index (sample<b>0 .. sample<b>9.json: block b): a full
    # block is one job of rule monte_carlo_batch; the samples of the last block, when the
    # study stops inside it, are one job each (rule monte_carlo_sample). Raising `samples`
    # runs the new samples, and redoes the old ones of a block it fills (the same files).
    _MC_FULL_BLOCKS = MC_STUDY.samples // 10
    _MC_TAIL = f"{_MC_FULL_BLOCKS:04d}[0-9]" if MC_STUDY.samples % 10 else "(?!)"

    rule monte_carlo_sample:
        input:
            unpack(mc_fmu_inputs),
            code=code_of("monte_carlo_sample"),
        output:
            json=f"{RES}/monte_carlo/{{law}}/{{params}}/sample{{i}}.json",
        wildcard_constraints:
            i=_MC_TAIL,
        params:
            spec=lambda wc: json.dumps(MC_STUDY.job_spec(wc.law, wc.params, int(wc.i)),
                                       sort_keys=True),
        conda:
            "../envs/fxsmc.yaml"
        log:
            f"{RES}/logs/monte_carlo/{{law}}/{{params}}/sample{{i}}.log",
        threads: 1
        script:
            "../scripts/monte_carlo_sample.py"

    if _MC_FULL_BLOCKS:

        rule monte_carlo_batch:
            input:
                unpack(mc_fmu_inputs),
                code=code_of("monte_carlo_batch"),
            output:
                [f"{RES}/monte_carlo/{{law}}/{{params}}/sample{{block}}{d}.json"
                 for d in range(10)],
            wildcard_constraints:
                block="|".join(f"{b:04d}" for b in range(_MC_FULL_BLOCKS)),
            params:
                specs=lambda wc: json.dumps(
                    [MC_STUDY.job_spec(wc.law, wc.params, int(wc.block) * 10 + d)
                     for d in range(10)], sort_keys=True),
            conda:
                "../envs/fxsmc.yaml"
            log:
                [f"{RES}/logs/monte_carlo/{{law}}/{{params}}/sample{{block}}{d}.log"
                 for d in range(10)],
            threads: 1
            script:
                "../scripts/monte_carlo_batch.py"

    # only the samples: snakemake --cores all monte_carlo
    rule monte_carlo:
        input:
            mc_sample_files(),
