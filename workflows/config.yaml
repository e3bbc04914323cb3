# The default sweep: the paper's experiment and the studies that go past it.
# Every key maps onto cosim.scenario.Scenario (units in the names); the schema is
# workflows/config.schema.yaml. Runs land in results/runs/<law>/<params>/<ic>/s<scale>/.
#
# Which config a run uses (workflows/rules/common.smk):
#   - without --configfile: this file;
#   - with --configfile F (or several, merged in order): F instead of this file, nothing of
#     it inherited (workflows/smoke.yaml runs its two runs, not the studies below);
#   - then --config KEY=VALUE merged over that, mappings key by key, anything else replaced,
#     the values typed as the schema says, e.g.
#       snakemake --cores all --config 'recording={"encoding": "json"}' 'defaults={"substeps": 20}'
#     is this file with JSON recordings and 20 plant substeps.
#     (a nested key is given as a mapping like these: Snakemake refuses defaults.substeps=20)
# Only some studies: --config only_studies=paper_case,monte_carlo runs those named;
# --config 'studies={"beta": null}' switches one off.
# A bad config stops the workflow before any job, one line per problem naming the key (and
# the nearest valid name when it is misspelt).

results: results

# The figures' PNG resolution (300 for print; the SVGs are vector graphics either way) and
# the clip's length (null: the whole run; a number: its first seconds).
figures:
  dpi: 110
  clip_s: null

# How runs are recorded: ros1 (ros1msg, the default: the same values as json, bit for bit,
# written about 6x faster and read faster) or json (JSON-schema channels); Foxglove reads
# both (see the README's Performance section).
recording:
  encoding: ros1

# Scenario fields shared by every run (the paper's Section 4 values).
defaults:
  duration_s: 20.0
  step_s: 0.001
  substeps: 10
  plant: pybullet
  via: fmu
  disturbance_scale: 1.0

# Per-law parameter overrides applied to every run of that law (empty = the named set).
# CTC (computed-torque control) is not in the paper: the classical reference, with its own
# `paper` and `equal-gain` sets (controllers/params.py, the report's deviations).
gains:
  FxNTSMC: {}
  NFTSMC1: {}
  NFTSMC2: {}
  CTC: {}

# Initial conditions besides the built-in `paper` (p(0) = (-1.6, -1, -0.5) rad) and
# `on-path` (p_d(0)): q0 = p_d(0) + offset_rad, dq0 = 0.
initial_conditions:
  err0.3: {offset_rad: [0.3, -0.3, 0.3]}
  err0.8: {offset_rad: [0.8, -0.8, 0.8]}
  err1.5: {offset_rad: [1.5, -1.5, 1.5]}
  err2.5: {offset_rad: [2.5, -2.5, 2.5]}
  err4: {offset_rad: [4.0, -4.0, 4.0]}

studies:
  paper_case:
    laws: [FxNTSMC, NFTSMC1, NFTSMC2, CTC]
    params: [paper, equal-gain]
    ics: [paper]
    scales: [0.2]
  uncertainty:
    laws: [FxNTSMC, NFTSMC1, NFTSMC2, CTC]
    params: [paper]
    ics: [paper]
    scales: [0.0, 0.1, 0.2, 0.3, 0.4]
  initial_condition:
    laws: [FxNTSMC, NFTSMC1, NFTSMC2, CTC]
    params: [paper]
    ics: [on-path, err0.3, err0.8, err1.5, err2.5, err4]
    scales: [0.2]
  # The baselines' equal-gain set is their paper set, so only the proposed law varies.
  initial_condition_equal_gain:
    laws: [FxNTSMC]
    params: [equal-gain]
    ics: [on-path, err0.3, err0.8, err1.5, err2.5, err4]
    scales: [0.2]
  # The paper does not say which IK branch its reference uses. The branch nearest p(0) (the
  # paper case) puts q1 near -pi, where the -2.2 q1^3 disturbance term reaches ~68 N m and
  # the lumped uncertainty exceeds the baselines' switching gain 13.1; front/up keeps it
  # below. The same paper case on that branch shows how much Table 4 depends on the choice.
  ik_branch:
    laws: [FxNTSMC, NFTSMC1, NFTSMC2, CTC]
    params: [paper, equal-gain]
    ics: [paper]
    scales: [0.2]
    ik_branch: front-up
  beta:
    laws: [FxNTSMC]
    params: [paper, equal-gain]
    ics: [paper]
    scales: [0.2]
    overrides: [{beta: 2.2}, {beta: 2.5}, {beta: 3.0}]
  # What a real controller meets, one effect at a time around the paper case
  # (cosim/implementation.py; the report's "Beyond the paper: sampling, delay, noise and
  # encoder"): the controller period h with the plant's substep held at 0.1 ms, a
  # measurement-to-torque delay of d steps, white noise (sigma_q rad, sigma_dq rad/s) on the
  # measured q and dq, an encoder of N counts per revolution (q quantised, dq from its
  # difference). The centre (h = 1 ms, no effect) is the paper case's run, shared by every
  # axis; each other value runs in results/runs/<law>/<set>-<effects>/paper/s0.2/, e.g.
  # paper-delay_steps1, paper-step_s0.0005-substep_s0.0001, paper-encoder_counts4096.
  # (substep_s here is held on the step_s axis only; the other axes run the defaults')
  implementation:
    laws: [FxNTSMC, NFTSMC1, NFTSMC2]
    params: [paper]
    params_by_law: {FxNTSMC: [paper, equal-gain]}
    ics: [paper]
    scales: [0.2]
    substep_s: 1.0e-4
    axes:
      step_s: [0.0005, 0.001, 0.002, 0.005]
      delay_steps: [0, 1, 2, 5]
      noise: [[0.0, 0.0], [1.0e-5, 1.0e-3], [1.0e-4, 1.0e-2], [1.0e-3, 1.0e-1]]
      encoder_counts: [null, 1048576, 65536, 4096]   # none, 2^20, 2^16, 2^12
  # The paper case as a standard FMI system, run by fmpy instead of our master: the .ssp and
  # the system FMU of each law and set land in results/system/<law>/<set>/ (artifacts), and
  # the report compares their metrics with our master on the same plant model.
  fmi_system:
    laws: [FxNTSMC, NFTSMC1, NFTSMC2, CTC]
    params: [paper, equal-gain]
    ics: [paper]
    scales: [0.2]
  # Robustness over uncertain robots (workflows/rules/monte_carlo.smk): per law and set,
  # `samples` plants drawn from the distributions below (uniform [low, high]; relative ones
  # multiply the nominal value by 1 + u), each against the controller's nominal model
  # (Table 2 x (1 - uncertainty_scale)), results in results/monte_carlo/<law>/<set>/.
  # Sample i is a pure function of (seed, i): raising `samples` runs only the new ones, e.g.
  #   snakemake --cores all --config 'studies={"monte_carlo": {"samples": 10000}}'
  # (a --config mapping merges key by key; the target comes before --config). What samples
  # cost (time per sample, the projection for 10,000 per law, disk) is measured by
  # `fxsmc bench` and stated once, in the README's Performance section; for many samples use
  # a cluster (workflows/profiles/slurm batches them). A few without Snakemake:
  #   fxsmc monte-carlo --law NFTSMC2 --samples 5 --out results/mc-try
  monte_carlo:
    laws: [FxNTSMC, NFTSMC1, NFTSMC2, CTC]
    params: [paper]
    samples: 30
    seed: 0
    uncertainty_scale: 0.2
    ic: paper
    distributions:
      mass_rel: [-0.2, 0.2]          # each link's mass
      com_rel: [-0.2, 0.2]           # each link's CoM (its distance from the joint)
      inertia_rel: [-0.2, 0.2]       # each link's second moments of mass, per axis
      payload_kg: [0.0, 2.0]         # a payload at the tool point
      friction_rel: [-0.3, 0.3]      # each joint's Coulomb and viscous friction
      tau_ext_amp_rel: [-0.3, 0.3]   # each joint's external torque
      tau_ext_phase_rad: [-3.141592653589793, 3.141592653589793]
      ic_offset_rad: [-0.1, 0.1]     # each joint's initial position
