# One job per run: simulate, record to MCAP, and write the run's metrics beside it (computed
# from memory, equal bit for bit to `fxsmc metrics` of the recording).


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
