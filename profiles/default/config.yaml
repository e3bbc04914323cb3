# This workflow's default command-line settings: Snakemake reads profiles/default/ beside
# the Snakefile on every run (`--workflow-profile none` skips it); a --profile (e.g.
# workflows/profiles/slurm) adds to it.
#
# Interrupt anywhere, run the same command again: Snakemake marks the outputs of each
# running job as incomplete and, when the job is stopped (Ctrl-C, a kill, a lost node)
# before it reports back, keeps the mark on whichever of its outputs are already on disk. A
# rule with several outputs (the figures, the tables) is often stopped between two of them;
# without this setting the next run stops with IncompleteFilesException. With it the marked
# jobs are redone: a marked file is never taken as complete.
rerun-incomplete: true
