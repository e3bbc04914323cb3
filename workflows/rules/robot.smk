# The robot (Table 2 as a URDF), then each law's FMU built from it and validated, as
# FMI 2.0 (results/fmus/<Law>.fmu, what the runs use) and as FMI 3.0
# (results/fmus/fmi3/<Law>.fmu, arrays with a Dimension; the same C core).

FMI_VERSIONS = {2: "", 3: "fmi3/"}      # FMI version -> folder under results/fmus/

# every law the config runs, in both versions, each validated: in the default target, and
# listed (file, version, size, sha256, token, validation) in the report's provenance
FMU_VALIDATIONS = {f"{law}/fmi{v}": f"{RES}/fmus/{folder}{law}.validation.txt"
                   for law in LAWS_RUN for v, folder in FMI_VERSIONS.items()}


rule urdf:
    input:
        code=code_of("urdf"),
    output:
        f"{RES}/robot/arm3.urdf",
    conda:
        "../envs/fxsmc.yaml"
    log:
        f"{RES}/logs/urdf.log",
    script:
        "../scripts/urdf.py"


# Priorities: the FMI 2.0 FMUs and their validation first (every run's batch, sample batch
# and system job waits for its own law's, none for another law's or an FMI 3.0 one:
# tests/test_workflow_fmus.py), the FMI 3.0 ones beside the runs (priority 1: nothing but
# the report waits for them, and at 0 they could fall among the last jobs, just before it).
rule fmu:
    input:
        urdf=f"{RES}/robot/arm3.urdf",
        code=lambda wc: code_of("fmu_build") + law_code(wc.law),
    output:
        f"{RES}/fmus/{{law}}.fmu",
    priority: 3
    conda:
        "../envs/fxsmc.yaml"
    params:
        fmi_version=2,
    log:
        f"{RES}/logs/fmu/{{law}}.log",
    script:
        "../scripts/fmu_build.py"


rule fmu_fmi3:
    input:
        urdf=f"{RES}/robot/arm3.urdf",
        code=lambda wc: code_of("fmu_build") + law_code(wc.law),
    output:
        f"{RES}/fmus/fmi3/{{law}}.fmu",
    priority: 1
    params:
        fmi_version=3,
    conda:
        "../envs/fxsmc.yaml"
    log:
        f"{RES}/logs/fmu/fmi3/{{law}}.log",
    script:
        "../scripts/fmu_build.py"


rule validate_fmu:
    input:
        fmu=f"{RES}/fmus/{{law}}.fmu",
        code=code_of("fmu_validate"),
    output:
        f"{RES}/fmus/{{law}}.validation.txt",
    priority: 3
    conda:
        "../envs/fxsmc.yaml"
    log:
        f"{RES}/logs/fmu/{{law}}.validate.log",
    script:
        "../scripts/fmu_validate.py"


rule validate_fmu_fmi3:
    input:
        fmu=f"{RES}/fmus/fmi3/{{law}}.fmu",
        code=code_of("fmu_validate"),
    output:
        f"{RES}/fmus/fmi3/{{law}}.validation.txt",
    priority: 1
    conda:
        "../envs/fxsmc.yaml"
    log:
        f"{RES}/logs/fmu/fmi3/{{law}}.validate.log",
    script:
        "../scripts/fmu_validate.py"
