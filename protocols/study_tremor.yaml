# Postural tremor suppression across patients and tremor frequencies, for every FES
# controller: `fes-bench study protocols/study_tremor.yaml --out runs/study_tremor`.
# 600 runs of about 13 s on one core each (a run also simulates its no-FES twin, for the
# reduction metric): over an hour on this 2-core machine; see docs/studies.md for a Dask cluster.
name: study_tremor
description: >-
  The postural elbow tremor protocol over the patients of study_predictor_elbow (same
  parameters, runs and seed, so the same sampled patients: every muscle's max isometric force
  +-30 %, optimal fiber length +-10 %, tendon slack length +-5 %, forearm mass +-20 %, Thelen
  or Millard) and a tremor frequency of 4-8 Hz; PID, the section 5.9 predictor-based
  controller and CMC (full state) face the same patients. Ranked by tremor reduction (band power against the
  no-FES twin).
base: tremor_postural_elbow.yaml
perturb:
  muscles.*.max_isometric_force: {relative: [-0.3, 0.3], per_muscle: independent}
  muscles.*.optimal_fiber_length: {relative: [-0.1, 0.1], per_muscle: independent}
  muscles.*.tendon_slack_length: {relative: [-0.05, 0.05], per_muscle: independent}
  bodies.r_ulna_radius_hand.mass: {relative: [-0.2, 0.2]}
  model.muscle_model: {values: [thelen, millard]}
  tremor.frequency_hz: {range: [4.0, 8.0]}
sampling:
  method: latin_hypercube
  runs: 200
  seed: 1
controllers:
  - pid
  - name: predictor
    # section 5.9 tuning (protocols/predictor_elbow_sine.yaml); the mapping is the base's
    params:
      filter_polynomial: [1, 40, 600, 4000, 10000]
      control_polynomial: [1, 4.0, 5.31, 2.34, 0.0]
      gamma: 500000.0
      k_c: 100.0
      h0: 0.001
      alpha_min: [-100, -100, -100, -100]
      alpha_max: [100, 100, 100, 100]
      alpha_0: [-4, 6, -4, 1]
      beta_min: [0, 0, 0, -100]
      beta_max: [0, 0, 0, 100]
      beta_0: [0, 0, 0, 1]
      sigma_min: -30.0
      sigma_max: 30.0
      sigma_0: 0.0
      u_max: 1.0
  - name: cmc
    # OpenSim's Computed Muscle Control observes the full state (a model-based upper bound);
    # it emits one excitation per muscle (no mapping) every cmc_time_window = 10 ms
    rate_hz: 100.0
    mapping: {}
summary:
  rank_by: tremor.r_elbow_flex.reduction_percent
  worse: lower
  worst: 5
  metrics: ["tremor.*.reduction_percent", "tremor.*.band_power_deg2", "tremor.*.peak_to_peak_deg",
            "tremor.*.voluntary_rms_error_deg", "*.settled.rms_error_deg"]
