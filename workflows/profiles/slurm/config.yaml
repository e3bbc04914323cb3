# Snakemake profile for a SLURM cluster (snakemake-executor-plugin-slurm, pinned in
# requirements/constraints.txt):
#   snakemake --profile workflows/profiles/slurm
# Jobs go to the cluster's default partition under the account the plugin finds for you.
# For your site, set them here (or in a copy of this directory), e.g. under default-resources:
#   slurm_partition: "compute"
#   slurm_account: "my_project"
# (--default-resources on the command line replaces this whole list, so edit it rather than
# override one entry.) A cluster without an accounting database (no sacct) also needs
# --slurm-status-command squeue, with MinJobAge >= 3 x --slurm-init-seconds-before-status-checks.
executor: slurm
jobs: 200
latency-wait: 60
retries: 1
rerun-incomplete: true
printshellcmds: true
default-resources:
  runtime: 15        # minutes, per cluster job (a smoke run takes seconds, a 20 s run ~1 min)
  mem_mb: 1500
  cpus_per_task: 1
set-resources:
  report:
    runtime: 10
    mem_mb: 4000
# Each cluster job starts its own Snakemake (a few seconds), so a run's recording and its
# metrics are one cluster job, a law's FMU build and its validation another, and the tables,
# figures and report (small, and each waiting for the one before) a last one.
groups:
  simulate: run
  metrics: run
  fmu: fmu
  validate_fmu: fmu
  tables: summary
  paper_figures: summary
  paper_figures_equal_gain: summary
  study_figures: summary
  report: summary
  monte_carlo_sample: mc
# The Monte Carlo study's samples (seconds each) are batched: up to 20 samples per cluster job
# (20 independent jobs of the group `mc`). For 10,000 samples raise it (e.g. mc=200) and
# the runtime with it; each batch asks for the resources of its samples laid out in series
# where they exceed the job's limits (Snakemake sums parallel jobs' resources in a group).
group-components:
  mc: 20
