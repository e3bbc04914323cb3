# The paper case as a standard FMI system (the fmi_system study): per law and set, the .ssp
# and the system FMU (artifacts under results/system/<law>/<set>/), their runs under fmpy,
# our master on the same plant model, the metrics of each, and results/system/system.csv
# for the report (reports/system_report.py).

SYSTEM_STUDY = "fmi_system"
SYSTEM_VIAS = ["master", "fmu", "ssp", "ssp-jacobi"]


# '<law>/<set label>' -> RunSpec: one per law and set (the schema allows the study one
# initial condition, scale and override set: the files are named by law and set only)
SYSTEM_CASES = {f"{r.law}/{r.run_label}": r for r in RUNS.values()
                if SYSTEM_STUDY in r.studies}
SYSTEM_TABLE = [f"{RES}/system/system.csv", f"{RES}/system/system.md"] if SYSTEM_CASES else []


wildcard_constraints:
    via="fmu|ssp|ssp-jacobi|master",


if SYSTEM_CASES:

    rule system_build:
        input:
            fmu=f"{RES}/fmus/{{law}}.fmu",
            validation=f"{RES}/fmus/{{law}}.validation.txt",
            code=code_of("system_build"),
        output:
            ssp=f"{RES}/system/{{law}}/{{params}}/{{law}}.ssp",
            fmu=f"{RES}/system/{{law}}/{{params}}/{{law}}-system.fmu",
        params:
            scenario=lambda wc: json.dumps(
                SYSTEM_CASES[f"{wc.law}/{wc.params}"].scenario.to_dict(), sort_keys=True),
            outdir=lambda wc, output: os.path.dirname(output.ssp),
        conda:
            "../envs/fxsmc.yaml"
        log:
            f"{RES}/logs/system/{{law}}/{{params}}/build.log",
        script:
            "../scripts/system_build.py"

    rule system_run:
        input:
            system=lambda wc: (f"{RES}/system/{wc.law}/{wc.params}/{wc.law}-system.fmu"
                               if wc.via == "fmu"
                               else f"{RES}/system/{wc.law}/{wc.params}/{wc.law}.ssp"),
            code=code_of("system_run"),
        output:
            mcap=f"{RES}/system/{{law}}/{{params}}/{{via}}.mcap",
        wildcard_constraints:
            via="fmu|ssp|ssp-jacobi",
        params:
            schedule=lambda wc: "jacobi" if wc.via == "ssp-jacobi" else "ordered",
            encoding=config.get("recording", {}).get("encoding", "ros1"),
        conda:
            "../envs/fxsmc.yaml"
        log:
            f"{RES}/logs/system/{{law}}/{{params}}/{{via}}.log",
        script:
            "../scripts/system_run.py"

    # our master on the plant model the plant FMU repeats (the RK4 reference plant)
    rule system_master:
        input:
            urdf=f"{RES}/robot/arm3.urdf",
            fmu=f"{RES}/fmus/{{law}}.fmu",
            validation=f"{RES}/fmus/{{law}}.validation.txt",
            code=code_of("simulate"),
        output:
            mcap=f"{RES}/system/{{law}}/{{params}}/master.mcap",
        params:
            scenario=lambda wc: json.dumps(
                {**SYSTEM_CASES[f"{wc.law}/{wc.params}"].scenario.to_dict(),
                 "plant": "reference"}, sort_keys=True),
            encoding=config.get("recording", {}).get("encoding", "ros1"),
        conda:
            "../envs/fxsmc.yaml"
        log:
            f"{RES}/logs/system/{{law}}/{{params}}/master.log",
        script:
            "../scripts/simulate.py"

    rule system_metrics:
        input:
            mcap=f"{RES}/system/{{law}}/{{params}}/{{via}}.mcap",
            code=code_of("metrics"),
        output:
            json=f"{RES}/system/{{law}}/{{params}}/{{via}}.metrics.json",
        conda:
            "../envs/fxsmc.yaml"
        log:
            f"{RES}/logs/system/{{law}}/{{params}}/{{via}}.metrics.log",
        script:
            "../scripts/metrics.py"

    rule system_table:
        input:
            metrics=[f"{RES}/system/{case}/{via}.metrics.json"
                     for case in SYSTEM_CASES for via in SYSTEM_VIAS],
            artifacts=[f"{RES}/system/{case}/{case.split('/')[0]}{ext}"
                       for case in SYSTEM_CASES for ext in (".ssp", "-system.fmu")],
            code=code_of("system_table"),
        output:
            csv=SYSTEM_TABLE[0],
            md=SYSTEM_TABLE[1],
        params:
            metrics={f"{case}/{via}": f"{RES}/system/{case}/{via}.metrics.json"
                     for case in SYSTEM_CASES for via in SYSTEM_VIAS},
        conda:
            "../envs/fxsmc.yaml"
        log:
            f"{RES}/logs/system/table.log",
        script:
            "../scripts/system_table.py"
