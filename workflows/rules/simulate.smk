# One job per run: simulate and record to MCAP, then its metrics (from the file).


rule simulate:
    input:
        unpack(simulate_inputs),
    output:
        mcap=f"{RES}/runs/{{law}}/{{params}}/{{ic}}/s{{scale}}/run.mcap",
    params:
        scenario=scenario_json,
        encoding=config.get("recording", {}).get("encoding", "json"),
    conda:
        "../envs/fxsmc.yaml"
    log:
        f"{RES}/logs/simulate/{{law}}/{{params}}/{{ic}}/s{{scale}}.log",
    threads: 1
    script:
        "../scripts/simulate.py"


rule metrics:
    input:
        mcap=f"{RES}/runs/{{law}}/{{params}}/{{ic}}/s{{scale}}/run.mcap",
        code=code_of("metrics"),
    output:
        json=f"{RES}/runs/{{law}}/{{params}}/{{ic}}/s{{scale}}/metrics.json",
    conda:
        "../envs/fxsmc.yaml"
    log:
        f"{RES}/logs/metrics/{{law}}/{{params}}/{{ic}}/s{{scale}}.log",
    script:
        "../scripts/metrics.py"
