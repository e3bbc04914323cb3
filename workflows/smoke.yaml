# The same pipeline on two short runs, for CI:
#   snakemake --cores 2 --configfile workflows/smoke.yaml
# A --configfile replaces workflows/config.yaml (nothing of it is inherited); --config on
# top merges over this file.
# Its own results folder, so that it never overwrites the full sweep's report and tables:
results: results/smoke
defaults:
  duration_s: 2.5
  step_s: 0.001
  substeps: 10
  plant: pybullet
  via: fmu
  disturbance_scale: 1.0
gains: {FxNTSMC: {}, NFTSMC1: {}, NFTSMC2: {}, CTC: {}}
initial_conditions: {}
studies:
  paper_case:
    laws: [FxNTSMC, NFTSMC2]
    params: [paper]
    ics: [paper]
    scales: [0.2]
