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
  monte_carlo_sample:  # one sample: a 20 s run simulated in memory, seconds
    runtime: 2
  monte_carlo_batch:   # ten samples in one process (workflows/rules/simulate.smk)
    runtime: 15
# Each cluster job starts its own Snakemake (a few seconds), so a law's FMU build and its
# validation are one cluster job (per FMI version), and the tables, figures and report
# (small, and each waiting for the one before) a last one. The runs are batched by the
# workflow itself (a batch of up to `batch_runs` runs of one law and set is one job, its
# rule simulate_<law>_<set>, or simulate_<law>_<set>_effects_<axis> for the runs with
# implementation effects, its runtime asked for by the rule): each batch one cluster job.
# A run's metrics are written by its batch job.
groups:
  fmu: fmu
  validate_fmu: fmu
  fmu_fmi3: fmu
  validate_fmu_fmi3: fmu
  mc_table: summary
  mc_summary: summary
  mc_figures: summary
  tables: summary
  paper_figures: summary
  paper_figures_equal_gain: summary
  study_figures: summary
  report: summary
  monte_carlo_sample: mc
  monte_carlo_batch: mc
# The Monte Carlo study's samples (seconds each) are ten per job (monte_carlo_batch; the
# samples of a last, partial block of ten one job each), and those jobs are grouped: up to
# 2 jobs of the group `mc` per cluster job, 20 samples (for 10,000 samples raise it, e.g.
# mc: 20). A group asks Slurm for the sum of what its jobs run at once, and `cores` caps
# that: a cluster job runs `cores` of its jobs at a time (layers of them in series), asking
# for `cores` CPUs, `cores` x mem_mb and the layers' runtimes added up (2 cores: one layer
# of two batches, 15 min). `cores` limits one cluster job, not the cluster: jobs (200) limits
# how many are queued at once.
group-components:
  mc: 2
cores: 2
