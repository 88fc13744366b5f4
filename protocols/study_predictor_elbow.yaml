# Robustness of the chapter-5 elbow tracking controller across patients.
# Base: protocols/pid_elbow_sine.yaml until protocols/predictor_elbow_sine.yaml lands
# (then switch `base:` and `controllers:`); `fes-bench study` on this file runs it.
name: study_predictor_elbow
description: >-
  Elbow tracking of 25 sin(t) + 90 deg over 200 perturbed patients: every muscle's max
  isometric force (+-30 %), optimal fiber length (+-10 %) and tendon slack length (+-5 %)
  independently, forearm mass +-20 %, Thelen or Millard muscles; 5 s runs, Latin hypercube.
base: pid_elbow_sine.yaml
overrides:
  simulation: {duration: 5.0}
perturb:
  muscles.*.max_isometric_force: {relative: [-0.3, 0.3], per_muscle: independent}
  muscles.*.optimal_fiber_length: {relative: [-0.1, 0.1], per_muscle: independent}
  muscles.*.tendon_slack_length: {relative: [-0.05, 0.05], per_muscle: independent}
  bodies.r_ulna_radius_hand.mass: {relative: [-0.2, 0.2]}
  model.muscle_model: {values: [thelen, millard]}
sampling:
  method: latin_hypercube
  runs: 200
  seed: 1
controllers: [pid]
summary:
  rank_by: r_elbow_flex.settled.rms_error_deg
  worse: higher
  worst: 5
