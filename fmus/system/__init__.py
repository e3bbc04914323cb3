"""The paper's experiment as a standard FMI system: SSP 1.0 archives and a system FMU.

model.py      SystemSpec (components, connections, parameter values) checked against the FMUs
ssp.py        SystemStructure.ssd + .ssv writer/reader, SSP 1.0 schema validation
container.py  the same system as one FMU (fmpy's container FMU), and its consistency check
scenario.py   the system of a Scenario (reference, law, plant) and the channel mapping
cli.py        `fxsmc system build` and `fxsmc system run`
"""
