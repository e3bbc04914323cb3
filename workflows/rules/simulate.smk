# One job per run: simulate, record to MCAP, and write the run's metrics beside it (computed
# from memory, equal bit for bit to `fxsmc metrics` of the recording).
# And one job per Monte Carlo sample (workflows/rules/monte_carlo.smk): the sampled robot
# simulated, its metrics from memory, no recording.


rule simulate:
    input:
        unpack(simulate_inputs),
    output:
        mcap=f"{RES}/runs/{{law}}/{{params}}/{{ic}}/s{{scale}}/run.mcap",
        json=f"{RES}/runs/{{law}}/{{params}}/{{ic}}/s{{scale}}/metrics.json",
    params:
        scenario=scenario_json,
        encoding=config.get("recording", {}).get("encoding", "ros1"),
    conda:
        "../envs/fxsmc.yaml"
    log:
        f"{RES}/logs/simulate/{{law}}/{{params}}/{{ic}}/s{{scale}}.log",
    threads: 1
    script:
        "../scripts/simulate.py"


if MC_STUDY is not None:

    rule monte_carlo_sample:
        input:
            unpack(mc_fmu_inputs),
            code=code_of("monte_carlo_sample"),
        output:
            json=f"{RES}/monte_carlo/{{law}}/{{params}}/sample{{i}}.json",
        wildcard_constraints:
            i="[0-9][0-9][0-9][0-9][0-9]+",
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

    # only the samples: snakemake --cores all monte_carlo
    rule monte_carlo:
        input:
            mc_sample_files(),
