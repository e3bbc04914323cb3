# The paper case as a standard FMI system (the fmi_system study): per law and set, the .ssp
# and the system FMU (artifacts under results/system/<law>/<set>/), their runs under fmpy
# (one job) and our master on the same plant model (another), the metrics of each written
# by its job, and results/system/system.csv for the report (reports/system_report.py).

SYSTEM_STUDY = "fmi_system"
SYSTEM_VIAS = ["master", "fmu", "ssp", "ssp-jacobi"]


# '<law>/<set label>' -> RunSpec: one per law and set (the schema allows the study one
# initial condition, scale and override set: the files are named by law and set only)
SYSTEM_CASES = {f"{r.law}/{r.run_label}": r for r in RUNS.values()
                if SYSTEM_STUDY in r.studies}
SYSTEM_TABLE = [f"{RES}/system/system.csv", f"{RES}/system/system.md"] if SYSTEM_CASES else []


if SYSTEM_CASES:

    rule system_build:
        input:
            fmu=f"{RES}/fmus/{{law}}.fmu",
            validation=f"{RES}/fmus/{{law}}.validation.txt",
            code=code_of("system_build"),
            law_code=lambda wc: law_code(wc.law),  # its parameter class writes the .ssv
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

    # the case's three fmpy runs in one job: the .ssp in its connection order (ssp.mcap) and
    # in Jacobi fashion (ssp-jacobi.mcap), and the system FMU, whose series equal ssp.mcap's
    # bit for bit: checked and stated in fmu-vs-ssp.txt instead of a second recording (a
    # difference fails the job, naming its first differing value, and writes nothing)
    # (fxsmc.system_cli.system_runs_step); each run's metrics from memory
    rule system_runs:
        input:
            ssp=f"{RES}/system/{{law}}/{{params}}/{{law}}.ssp",
            fmu=f"{RES}/system/{{law}}/{{params}}/{{law}}-system.fmu",
            code=code_of("system_runs"),
        output:
            ssp=f"{RES}/system/{{law}}/{{params}}/ssp.mcap",
            jacobi=f"{RES}/system/{{law}}/{{params}}/ssp-jacobi.mcap",
            same=f"{RES}/system/{{law}}/{{params}}/fmu-vs-ssp.txt",
            metrics=[f"{RES}/system/{{law}}/{{params}}/{via}.metrics.json"
                     for via in ("fmu", "ssp", "ssp-jacobi")],
        params:
            encoding=config.get("recording", {}).get("encoding", "ros1"),
        conda:
            "../envs/fxsmc.yaml"
        log:
            f"{RES}/logs/system/{{law}}/{{params}}/runs.log",
        script:
            "../scripts/system_runs.py"

    # our master on the plant model the plant FMU repeats (the RK4 reference plant)
    rule system_master:
        input:
            urdf=f"{RES}/robot/arm3.urdf",
            fmu=f"{RES}/fmus/{{law}}.fmu",
            validation=f"{RES}/fmus/{{law}}.validation.txt",
            code=code_of("simulate"),
            law_code=lambda wc: law_code(wc.law),  # a plug-in law's own files (common.smk)
        output:
            mcap=f"{RES}/system/{{law}}/{{params}}/master.mcap",
            json=f"{RES}/system/{{law}}/{{params}}/master.metrics.json",  # from memory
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
