# Snakemake profile for a SLURM cluster (snakemake-executor-plugin-slurm, pinned in
# requirements/constraints.txt). Every simulate job is one core for well under a minute:
#   snakemake --profile workflows/profiles/slurm
# Set the partition/account for your site below or with --default-resources.
executor: slurm
jobs: 200
latency-wait: 60
retries: 1
rerun-incomplete: true
printshellcmds: true
default-resources:
  slurm_partition: "compute"
  runtime: 15        # minutes
  mem_mb: 1500
  cpus_per_task: 1
set-resources:
  report:
    runtime: 10
    mem_mb: 4000
