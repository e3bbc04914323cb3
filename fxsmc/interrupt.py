"""A workflow step stopped by Ctrl-C ends with one line, not a traceback.

    with quiet_interrupt(snakemake.rule):     # in each workflows/scripts/*.py
        from reports.pipeline import report_step
        report_step(...)

Ctrl-C sends SIGINT to every process of the terminal's group: Snakemake and each job's
Python. Python's default is a KeyboardInterrupt traceback per job (often from inside an
import or matplotlib, tens of lines each); Snakemake reports each job's end anyway. Here a
job says in one line that it was interrupted and exits with 130 (128 + SIGINT, as a shell
does). The output being written was never renamed into place (filerules writes to a
temporary file, removed on the way out); a batch job's outputs finished before the
interrupt are in place, and Snakemake removes every output of a job that failed, so the
batch is redone whole. The workflow's default profile redoes a job whose
outputs Snakemake marked incomplete (profiles/default/config.yaml: rerun-incomplete), so the
same command again redoes the job. This module imports
nothing heavy, so that it is in place before the step's imports begin.
"""

from __future__ import annotations

import contextlib
import sys

INTERRUPTED_EXIT = 130  # 128 + SIGINT


@contextlib.contextmanager
def quiet_interrupt(rule: str):
    try:
        yield
    except KeyboardInterrupt:
        print(f"fxsmc: rule {rule} interrupted; run the same command again to resume",
              file=sys.stderr, flush=True)
        raise SystemExit(INTERRUPTED_EXIT) from None
