"""Native FMI 2.0 and FMI 3.0 co-simulation FMUs of the control laws, the plant and the reference
(see fmus/README.md).

    from fmus.build import build_fmu        # build_fmu(law, urdf_text, "out/FxNTSMC.fmu")
    from fmus.build import build_component_fmu  # ("plant" | "reference", urdf_text, out)
    from fmus.validate import check_fmu     # fmpy's validation plus run-time checks
    from fmus.session import FMUSession     # one instance, its log captured

The package imports nothing heavy at import time: `fxsmc.cli` imports `fmus.cli` for every
command.
"""
