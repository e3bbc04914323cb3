$schema: "https://json-schema.org/draft/2020-12/schema"
description: >-
  The fxsmc sweep configuration. Every run's scenario is `defaults` + the study's law,
  parameter set, initial condition and uncertainty scale (+ overrides); the typed
  cosim.scenario.Scenario checks the combination again before any job starts.
type: object
additionalProperties: false
required: [results, defaults, studies]
$defs:
  # The registry (controllers.params.PARAM_CLASSES) is the one list of the laws and of the
  # parameter sets: cosim.config_schema.load_schema sets these two enums from it when it
  # loads this file, so a registered law needs no edit here.
  law: {type: string, description: "a registered law (controllers.params.LAWS)"}
  param_set: {type: string, description: "a named set (controllers.params.PARAM_SETS)"}
  overrides:
    type: object
    description: "parameter name -> value (e.g. beta = 3.0); names are checked against the law"
    additionalProperties: {type: number}
  per_joint:
    type: array
    description: "one number per joint"
    items: {type: number}
    minItems: 1
  per_joint_nonneg:
    type: array
    description: "one number >= 0 per joint"
    items: {type: number, minimum: 0}
    minItems: 1
  range:
    type: array
    description: "[low, high] of a uniform distribution (low <= high; [0, 0]: not varied)"
    items: {type: number}
    minItems: 2
    maxItems: 2
  study:
    type: object
    additionalProperties: false
    required: [laws, params, ics, scales]
    properties:
      laws: {type: array, items: {$ref: "#/$defs/law"}, minItems: 1, uniqueItems: true}
      params:
        type: array
        items: {$ref: "#/$defs/param_set"}
        minItems: 1
        uniqueItems: true
      ics: {type: array, items: {type: string}, minItems: 1, uniqueItems: true}
      scales:
        type: array
        items: {type: number, minimum: 0, exclusiveMaximum: 1}
        minItems: 1
        uniqueItems: true
      overrides: {type: array, items: {$ref: "#/$defs/overrides"}, minItems: 1}
      ik_branch:
        type: string
        enum: [nearest, front-up, front-down, back-up, back-down]
        description: the circle's IK branch; nearest = nearest p(0) at t = 0 (the paper case)
      # the study's own controller period and implementation effects (over `defaults`;
      # each that is on suffixes the run label, cosim.sweep)
      step_s: {type: number, exclusiveMinimum: 0}
      # (in a study with a step_s axis: the substep held on that axis only)
      substep_s: {$ref: "#/$defs/substep_s"}
      delay_steps: {$ref: "#/$defs/delay_steps"}
      noise_q: {$ref: "#/$defs/noise_q"}
      noise_dq: {$ref: "#/$defs/noise_dq"}
      noise_seed: {$ref: "#/$defs/noise_seed"}
      encoder_counts: {$ref: "#/$defs/encoder_counts"}
      params_by_law:
        type: object
        description: "law -> its own list of sets in place of `params` (a mapping law: [set, ...], e.g. one law with [paper, equal-gain])"
        propertyNames: {$ref: "#/$defs/law"}
        additionalProperties:
          type: array
          items: {$ref: "#/$defs/param_set"}
          minItems: 1
          uniqueItems: true
      axes:
        type: object
        additionalProperties: false
        minProperties: 1
        description: >-
          one effect at a time around the study's centre (cosim/implementation.py); a value
          that sets nothing (d = 0, no noise, no encoder, the defaults' h) is the centre,
          one run shared by every axis; each other value gets its own folder, the effects
          in the run label as for a study's own effect keys (<set>-delay_steps1, ...)
        properties:
          step_s:
            type: array
            description: "the controller period h (s)"
            items: {type: number, exclusiveMinimum: 0}
            minItems: 1
            uniqueItems: true
          delay_steps:
            type: array
            description: "measurement-to-torque delay d (controller steps)"
            items: {type: integer, minimum: 0}
            minItems: 1
            uniqueItems: true
          noise:
            type: array
            description: "[sigma_q rad, sigma_dq rad/s] of the white noise on the measured q, dq"
            items:
              type: array
              items: {type: number, minimum: 0}
              minItems: 2
              maxItems: 2
            minItems: 1
            uniqueItems: true
          encoder_counts:
            type: array
            description: "encoder counts per revolution N (null: no encoder, exact q and dq)"
            items: {type: [integer, "null"], minimum: 2}
            minItems: 1
            uniqueItems: true
  # The implementation effects (cosim.scenario, cosim/sensor.py); absent = off
  substep_s:
    type: number
    exclusiveMinimum: 0
    description: "the plant's substep in s, held while step_s varies: substeps = step_s / substep_s (an integer)"
  delay_steps:
    type: integer
    minimum: 0
    description: "measurement-to-torque delay d in controller steps (0: none); at most Sensor.fmu's capacity and fewer than the run's steps (cosim/run_limits.py, checked with the config)"
  noise_q: {type: number, minimum: 0, description: "sigma of white Gaussian noise on the measured q, rad"}
  noise_dq: {type: number, minimum: 0, description: "sigma of white Gaussian noise on the measured dq, rad/s"}
  noise_seed:
    type: integer
    minimum: 0
    maximum: 9223372036854775807
    description: "the noise generator's seed, 0 <= K < 2^63"
  encoder_counts:
    type: integer
    minimum: 2
    description: "an encoder of N counts per revolution: q quantised to 2 pi / N rad, dq its backward difference over h"
properties:
  results: {type: string, description: "output directory (relative to the working dir)"}
  batch_runs:
    type: integer
    minimum: 1
    default: 12
    description: "runs per simulate job, at most (workflows/rules/simulate.smk: the runs of one results/runs/<law>/<params>/ folder are one job, or several of this size)"
  figures:
    type: object
    additionalProperties: false
    description: "how the figures are written (reports/figures.py, reports/clip.py)"
    properties:
      dpi:
        type: integer
        minimum: 50
        maximum: 1200
        description: "the PNGs' resolution (default 110; 300 for print); the SVGs are vector"
      clip_s:
        type: [number, "null"]
        exclusiveMinimum: 0
        description: "the clip's first seconds only (default null: the whole run)"
  only_studies:
    type: array
    items: {type: string}
    minItems: 1
    uniqueItems: true
    description: >-
      run only these studies of the config (the others are left as they are, not run); on
      the command line `--config only_studies=paper_case,monte_carlo`. A study set to null
      (`--config 'studies={"beta": null}'`) is switched off.
  recording:
    type: object
    additionalProperties: false
    properties:
      encoding:
        type: string
        enum: [json, ros1]
        description: >-
          MCAP message encoding of every run: ros1 (ros1msg, the default: the same values
          as json bit for bit, written about 6x faster and read faster) or json
          (JSON-schema channels); Foxglove and cosim.recording.read_run read both
  defaults:
    type: object
    additionalProperties: false
    properties:
      duration_s: {type: number, exclusiveMinimum: 0}
      step_s: {type: number, exclusiveMinimum: 0}
      substeps: {type: integer, minimum: 1}
      plant: {type: string, enum: [pybullet, reference]}
      via: {type: string, enum: [python, fmu]}
      disturbance_scale: {type: number, minimum: 0}
      max_velocity_rps: {type: number, exclusiveMinimum: 0}
      substep_s: {$ref: "#/$defs/substep_s"}
      delay_steps: {$ref: "#/$defs/delay_steps"}
      noise_q: {$ref: "#/$defs/noise_q"}
      noise_dq: {$ref: "#/$defs/noise_dq"}
      noise_seed: {$ref: "#/$defs/noise_seed"}
      encoder_counts: {$ref: "#/$defs/encoder_counts"}
      # deprecated: nothing in a run is random; only 0 (the old default) is accepted
      seed: {type: integer}
      # f_r + tau_d and the circle (cosim.scenario.Scenario; absent = the paper's values)
      disturbance_model:
        type: string
        enum: [paper, none]
        description: "default: paper on the Table 2 arm, none on any other arm"
      friction_coulomb_nm: {$ref: "#/$defs/per_joint_nonneg"}
      friction_viscous_nms: {$ref: "#/$defs/per_joint_nonneg"}
      tau_ext_modulated_nms: {$ref: "#/$defs/per_joint"}
      tau_ext_cubic_nm: {$ref: "#/$defs/per_joint"}
      tau_ext_omega_rps: {type: number, description: "rad/s (paper: 10)"}
      tau_ext_phase_rad: {type: number, description: "rad (paper: -20)"}
      circle_center_m:
        type: array
        items: {type: number}
        minItems: 3
        maxItems: 3
        description: "the circle's centre (X, Y, Z) at t = 0 in m (paper: 0.85, 0.2, 0.7)"
      circle_radius_m: {type: number, exclusiveMinimum: 0, description: "m (paper: 0.2)"}
      circle_omega_rps: {type: number, description: "rad/s (paper: 0.5)"}
      circle_drift_mps: {type: number, description: "dX/dt of the centre, m/s (paper: -0.01)"}
  gains:
    type: object
    description: "law -> parameter overrides applied to every run of that law"
    propertyNames: {$ref: "#/$defs/law"}
    additionalProperties: {$ref: "#/$defs/overrides"}
  initial_conditions:
    type: object
    description: named initial conditions, q0 = p_d(0) + offset_rad
    additionalProperties:
      type: object
      additionalProperties: false
      required: [offset_rad]
      properties:
        offset_rad: {type: array, items: {type: number}, minItems: 1}
  studies:
    type: object
    minProperties: 1
    properties:
      fmi_system:
        description: >-
          The paper case as a standard FMI system (workflows/rules/system.smk): per law and
          set, results/system/<law>/<set>/<Law>.ssp and <Law>-system.fmu, run under fmpy
          (system FMU; SSP in its connection order and under fmpy's simulate_ssp) beside
          our master on the same plant model; one initial condition and one scale
        allOf:
          - {$ref: "#/$defs/study"}
          - properties:
              ics: {maxItems: 1}
              scales: {maxItems: 1}
              overrides: {maxItems: 1}
      monte_carlo:
        description: >-
          Samples of uncertain robots (workflows/rules/monte_carlo.smk, cosim/monte_carlo.py):
          per law, set and sample i, the plant is a sampled robot (plant/perturbation.py) and
          the controller keeps the nominal model Table 2 x (1 - uncertainty_scale); each sample
          writes results/monte_carlo/<law>/<set>/sample<i:05d>.json. Sample i is a pure
          function of (seed, i): more samples run only the new ones.
        type: object
        additionalProperties: false
        required: [laws, params, samples, distributions]
        properties:
          laws: {type: array, items: {$ref: "#/$defs/law"}, minItems: 1, uniqueItems: true}
          params:
            type: array
            items: {$ref: "#/$defs/param_set"}
            minItems: 1
            uniqueItems: true
          samples: {type: integer, minimum: 1, description: "N per law and set; at most cosim.monte_carlo.MAX_SAMPLES (checked with the config, before any job)"}
          seed: {type: integer, minimum: 0}
          uncertainty_scale: {type: number, minimum: 0, exclusiveMaximum: 1}
          ic:
            type: string
            enum: [paper, on-path]
            description: the initial position the sampled offset ic_offset_rad is added to
          duration_s:
            type: number
            exclusiveMinimum: 0
            description: each sample's duration (else defaults.duration_s)
          distributions:
            type: object
            additionalProperties: false
            description: >-
              uniform ranges of the perturbations (plant/perturbation.py): relative changes
              of each link's mass, CoM and second moments of mass (keeping the inertia
              physical), a tool payload (kg), per-joint factors on friction and on the
              external torque, the external torque's phase offset (rad) and the initial
              position offset (rad) per joint
            properties:
              mass_rel: {$ref: "#/$defs/range"}
              com_rel: {$ref: "#/$defs/range"}
              inertia_rel: {$ref: "#/$defs/range"}
              payload_kg: {$ref: "#/$defs/range"}
              friction_rel: {$ref: "#/$defs/range"}
              tau_ext_amp_rel: {$ref: "#/$defs/range"}
              tau_ext_phase_rad: {$ref: "#/$defs/range"}
              ic_offset_rad: {$ref: "#/$defs/range"}
    additionalProperties: {$ref: "#/$defs/study"}
