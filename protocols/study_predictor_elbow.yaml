# Robustness of the chapter-5 adaptive predictor-based elbow controller across patients:
# `fes-bench study protocols/study_predictor_elbow.yaml --out runs/study_predictor_elbow`.
name: study_predictor_elbow
description: >-
  Dissertation section 5.9 elbow tracking (25 sin(t) + 90 deg, predictor-based output
  feedback) over 200 perturbed patients: every muscle's max isometric force (+-30 %), optimal
  fiber length (+-10 %) and tendon slack length (+-5 %) independently, forearm mass +-20 %,
  Thelen or Millard muscles; 5 s runs, Latin hypercube. The controller keeps the section 5.9
  tuning for every patient.
base: predictor_elbow_sine.yaml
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
controllers: [predictor]
summary:
  rank_by: r_elbow_flex.settled.rms_error_deg
  worse: higher
  worst: 5
