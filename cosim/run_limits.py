"""The limits before work of a run (cosim.scenario.Scenario checks them when it is made):
a scenario beyond them is refused up front, so the CLI, the workflow's config check (before
any job) and the FMI system builders read one rule, and nothing fills the memory or runs
for days first.

    RUN_MEMORY_BOUND_BYTES, run_bytes_per_step(n)   the run's arrays in memory
    MAX_SUBSTEPS, MAX_TOTAL_SUBSTEPS                one plant call; the run's substeps
    MAX_DELAY_STEPS                                 the torque delay (Sensor.fmu's capacity)
    limit_problems(scenario)                        one line per limit exceeded
"""

from __future__ import annotations

import re

# The torque delay: Sensor.fmu's capacity, fmus.sensor_fmu.MAX_DELAY_CAPACITY, which fxsmc
# run's loop keeps too (tests/test_limits.py: equal). Not imported from there: the scenario
# is read by every workflow step (the URDF's, the reports'), which must not depend on the
# FMU generator's files.
MAX_DELAY_STEPS = 1000

# A run keeps its per-step arrays in memory (cosim.loop.simulate: t and its float list,
# q_d/dq_d/ddq_d, the rows of q and dq as small arrays, tau, ddq, the diagnostics, then the
# stacked q/dq, delta, s, a_cmd, the observer's, the tool points; with an effect on the
# measured rows): for 3 joints 0.62 KiB per step measured in peak RSS with every effect off
# and 0.96 KiB with one on (FxNTSMC, 3 000 vs 23 000 steps); `run_bytes_per_step` bounds it
# (tests/test_limits.py traces it). The bound on those arrays is fixed, not a share of this
# machine's memory, so that a config valid on a laptop is valid on a cluster's node and the
# check is reproducible: 2 GiB, about 1.7 million steps of the Table 2 arm (28 min at
# h = 1 ms, 84 times the paper's run), still a fraction of a laptop with two jobs running.
RUN_MEMORY_BOUND_BYTES = 2 * 1024 ** 3
# A plant step's substeps: one C call of the native loop (plant/native.py) runs them without
# returning to Python, ~6 us each, and its buffers hold 5 x substeps x n doubles: 10 000
# keep one call under ~0.1 s (Ctrl-C is seen between calls) and a few MB.
MAX_SUBSTEPS = 10_000
# substeps over the run (n_steps x substeps): 1e10 at ~6 us each is about 17 h of one core
MAX_TOTAL_SUBSTEPS = 10 ** 10


def run_bytes_per_step(n_joints: int) -> int:
    """An upper bound of the bytes a run keeps per communication step for an arm of
    `n_joints` (the arrays of cosim.loop.simulate: about 25 doubles per joint plus the
    Python objects of a row; traced: 0.9 KiB per step for 3 joints with an effect on)."""
    return 512 + 256 * int(n_joints)


def n_joints(robot, urdf_text) -> int:
    """The joints of a scenario's `robot` (arm<N>: N; urdf: its text's revolute joints)."""
    if isinstance(robot, str) and robot[3:].isdigit():
        return int(robot[3:])
    found = re.findall(r"type\s*=\s*[\"']revolute[\"']", urdf_text or "")
    return max(1, len(found))


def limit_problems(s) -> list[str]:
    """The limits before work (RUN_MEMORY_BOUND_BYTES, MAX_SUBSTEPS, MAX_TOTAL_SUBSTEPS) of
    a cosim.scenario.Scenario whose duration, step and substeps are otherwise valid, one
    line per problem ("<field>: <rule>")."""
    p: list[str] = []
    n = n_joints(s.robot, s.urdf_text)
    per_step = run_bytes_per_step(n)
    k_max = RUN_MEMORY_BOUND_BYTES // per_step
    k = s.duration_s / s.step_s  # a float: 1e12 / 1e-9 must not become a 70-digit int first
    if k > k_max + 0.5:
        p.append(f"duration_s: {s.duration_s:g} s at a step of {s.step_s:g} s is {k:.3g} "
                 f"steps; a run holds at most {k_max} in memory ({per_step} bytes per step "
                 f"for {n} joints, {RUN_MEMORY_BOUND_BYTES / 1024 ** 3:g} GiB in all): a "
                 f"shorter run or a longer step")
    # the substeps the run will take: a held substep_s sets them (Scenario.__post_init__
    # does so only after these checks pass, so read it here from step_s / substep_s)
    sub = getattr(s, "substep_s", None)
    held = isinstance(sub, int | float) and not isinstance(sub, bool) and 0 < sub < float("inf")
    substeps = max(1, round(s.step_s / sub)) if held else s.substeps
    name = f"substep_s: {sub:g} s is {substeps} substeps of step_s {s.step_s:g} s" if held \
        else f"substeps: {substeps}"
    if substeps > MAX_SUBSTEPS:
        p.append(f"{name} per step, more than {MAX_SUBSTEPS} (one plant call; a finer "
                 f"substep than h / {MAX_SUBSTEPS} is not physics)")
    elif not p and round(k) * substeps > MAX_TOTAL_SUBSTEPS:
        p.append(f"{name} x {round(k)} steps = {round(k) * substeps:.3g} substeps in all, "
                 f"more than {MAX_TOTAL_SUBSTEPS:.0e} (about 17 h of one core)")
    return p
