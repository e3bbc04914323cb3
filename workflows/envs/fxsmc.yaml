# The software every rule runs with (for `snakemake --use-conda`; by default the rules run in
# the environment that .ci/setup creates, with the same pinned versions).
channels:
  - conda-forge
dependencies:
  - python=3.11
  - pip
  - c-compiler  # the FMU build compiles generated C
  - pip:
      - -r ../../requirements/constraints.txt
      - -e ../..
