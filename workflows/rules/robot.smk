# The robot (Table 2 as a URDF), then each law's FMU built from it and validated.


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


rule fmu:
    input:
        urdf=f"{RES}/robot/arm3.urdf",
        code=code_of("fmu_build"),
    output:
        f"{RES}/fmus/{{law}}.fmu",
    conda:
        "../envs/fxsmc.yaml"
    log:
        f"{RES}/logs/fmu/{{law}}.log",
    script:
        "../scripts/fmu_build.py"


rule validate_fmu:
    input:
        fmu=f"{RES}/fmus/{{law}}.fmu",
        code=code_of("fmu_validate"),
    output:
        f"{RES}/fmus/{{law}}.validation.txt",
    conda:
        "../envs/fxsmc.yaml"
    log:
        f"{RES}/logs/fmu/{{law}}.validate.log",
    script:
        "../scripts/fmu_validate.py"
