"""The paper's experiment as a standard FMI system: SSP 1.0 archives and a system FMU.

model.py      SystemSpec (components, connections, parameter values) checked against the FMUs
ssp.py        SystemStructure.ssd + .ssv writer/reader (Real/Integer/Boolean bindings only)
schema.py     the SSP 1.0 namespaces, validation against the schemas fmpy ships
archive.py    reproducible zip writing, archive members that stay inside, both-or-none renames
container.py  the same system as one FMU (fmpy's container FMU), and its consistency check
instances.py  the component FMUs as fmpy instances (open, set, get)

The system of a Scenario is cosim/system_build.py, its runs cosim/system_run.py, the
commands fxsmc/system_cli.py.
"""
