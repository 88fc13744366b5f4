# Whole-arm postural tremor suppression across patients and tremor frequencies:
# `fes-bench study protocols/study_tremor_arm26.yaml --out runs/study_tremor_arm26`.
# 30 runs (each also simulates its no-FES twin, for the reduction metric); about 3 minutes on
# this 2-core machine. About a third of these patients cannot hold the posture at all: with BIClong
# Arm26's only shoulder flexor, no activation pattern holds 10 deg of elevation with the forearm
# at 90 deg (their runs end as errors that say so; a linear program on the same equilibrium
# forces agrees, checked on one). 30 samples leave 21 patients who can (docs/arm_canceller.md,
# "Across patients").
name: study_tremor_arm26
description: >-
  tremor_postural_arm26 (both joints free) over patients perturbed as in study_tremor (every
  muscle's max isometric force +-30 %, optimal fiber length +-10 %, tendon slack length +-5 %,
  forearm mass +-20 %, Thelen or Millard) and a tremor frequency of 4-8 Hz, with the whole-arm
  canceller (the base's default, its path table identified on the nominal patient only). Ranked
  by the shoulder's tremor reduction against each patient's own no-FES twin: the worst patients
  are those whose shoulder FES shakes most.
base: tremor_postural_arm26.yaml
perturb:
  muscles.*.max_isometric_force: {relative: [-0.3, 0.3], per_muscle: independent}
  muscles.*.optimal_fiber_length: {relative: [-0.1, 0.1], per_muscle: independent}
  muscles.*.tendon_slack_length: {relative: [-0.05, 0.05], per_muscle: independent}
  bodies.r_ulna_radius_hand.mass: {relative: [-0.2, 0.2]}
  model.muscle_model: {values: [thelen, millard]}
  tremor.oscillatory_drive.frequency_hz: {range: [4.0, 8.0]}
sampling:
  method: latin_hypercube
  runs: 30
  seed: 1
summary:
  rank_by: tremor.r_shoulder_elev.reduction_percent
  worse: lower
  worst: 5
  metrics: ["tremor.*.reduction_percent", "tremor.*.band_power_deg2", "tremor.*.mean_angle_deg",
            "tremor.*.above_band_power_deg2", "tremor.fes.*.mean_excitation"]
