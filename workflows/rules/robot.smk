# The robot: Table 2 as a URDF (deterministic text).


rule urdf:
    output:
        f"{RES}/robot/arm3.urdf",
    conda:
        "../envs/fxsmc.yaml"
    log:
        f"{RES}/logs/urdf.log",
    script:
        "../scripts/urdf.py"
