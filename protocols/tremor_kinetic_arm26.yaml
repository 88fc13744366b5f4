name: tremor_kinetic_arm26
description: >-
  Kinetic tremor of the whole arm: the patient moves both joints slowly (shoulder elevation
  5 +- 5 deg at 0.1 Hz, elbow 80 +- 15 deg at 0.2 Hz) with feed-forward holding excitations along
  the intended trajectory and a slow voluntary loop (100 ms delay); a 5 Hz oscillatory drive
  alternates between the flexors (BRA, BIClong, BICshort) and the extensors (TRIlat, TRImed,
  TRIlong) and through the biarticular BIClong and TRIlong shakes the shoulder too. FES sees only
  the measured joint angles and must remove the tremor at both joints and keep the voluntary
  motion. Default FES: arm_canceller (both joints). Variants:
  none, pid (both joints), predictor (elbow), predictor_mimo, asmc.
model:
  muscle_model: thelen
  initial_posture:
    units: deg
    angles: {r_shoulder_elev: 5.0, r_elbow_flex: 80.0}
  initial_activation: excitation
simulation:
  duration: 10.0
  timestep: 0.001
  seed: 5
reference:
  r_shoulder_elev:
    units: deg
    signal: {sine: {amplitude: 5.0, frequency_hz: 0.1, offset: 5.0}}
  r_elbow_flex:
    units: deg
    signal: {sine: {amplitude: 15.0, frequency_hz: 0.2, offset: 80.0}}
voluntary:
  mode: hold_posture
  target:
    r_shoulder_elev:
      units: deg
      signal: {sine: {amplitude: 5.0, frequency_hz: 0.1, offset: 5.0}}
    r_elbow_flex:
      units: deg
      signal: {sine: {amplitude: 15.0, frequency_hz: 0.2, offset: 80.0}}
  posture_loop: {kp: 0.4, kd: 0.04, delay: 0.1}
tremor:
  oscillatory_drive:
    frequency_hz: 5.0
    amplitude: 0.1
    onset: 0.5
    ramp: 0.5
    frequency_jitter_hz: 0.2
    amplitude_modulation: 0.1
sensors:
  noise_std: 0.05
  units: deg
# Default FES controller: the whole-arm canceller (docs/arm_canceller.md) with the path table
# identified on tremor_postural_arm26 (10, 90 deg) and a faster posture loop that follows the
# moving reference: the patient's own drive lags the elbow target by ~0.7 s at 0.2 Hz (no FES:
# 15.8 deg RMS). The elbow's gains are 4x below the 160 N m/rad at which the canceller diverged.
# Every free joint is scored; the other controllers are variants (fes-bench run --variant NAME).
controller:
  name: arm_canceller
  rate_hz: 1000.0
  params:
    frequency_weights: [0.0, 1.0]
    posture_lowpass_hz: 8.0
    posture_kp: [5.0, 40.0]
    posture_ki: [2.0, 40.0]
    posture_kd: [0.5, 2.0]
variants:
  none:
    controller: {name: none}
  pid:
    controller:
      name: pid
      rate_hz: 1000.0
      params: {kp: 3.0, ki: 6.0, kd: 0.15}
      mapping:
        r_shoulder_elev: {agonists: [BIClong], antagonists: [TRIlong]}
        r_elbow_flex: {agonists: [BRA, BICshort], antagonists: [TRIlat, TRImed]}
  # The predictor on the elbow only (the shoulder left to the patient), tremor tuning.
  predictor:
    controller:
      name: predictor
      rate_hz: 1000.0
      joints: [r_elbow_flex]
      params:
        filter_polynomial: [1, 12, 54, 108, 81]
        control_polynomial: [1, 9, 27, 27, 0]
        gamma: 400000.0
        k_c: 0.35
        h0: 0.1
      mapping:
        r_elbow_flex: {agonists: [BRA, BICshort], antagonists: [TRIlat, TRImed]}
  # Both joints: the tremor tuning with predictor_arm26_mimo's decoupling F = [[1, 0], [1, 1]].
  predictor_mimo:
    controller:
      name: predictor_mimo
      rate_hz: 1000.0
      params:
        filter_polynomial: [1, 12, 54, 108, 81]
        control_polynomial: [1, 9, 27, 27, 0]
        gamma: 400000.0
        k_c: [1.0, 0.35]
        h0: 0.1
        beta_min: [[0, 0, 0, 1, 0, 0, 0, -0.1], [0, 0, 0, 0.75, 0, 0, 0, 1]]
        beta_max: [[0, 0, 0, 1, 0, 0, 0, 0.1], [0, 0, 0, 1.25, 0, 0, 0, 1]]
        beta_0: [[0, 0, 0, 1, 0, 0, 0, 0], [0, 0, 0, 1, 0, 0, 0, 1]]
      mapping:
        r_shoulder_elev: {agonists: [BIClong], antagonists: [TRIlong]}
        r_elbow_flex: {agonists: [BRA, BICshort], antagonists: [TRIlat, TRImed]}
  # The chapter-2 chain (ASMC -> GRG -> backstepping, docs/asmc.md) on both joints, section 2.5's
  # gains (elbow 3, shoulder 11 1/s). Full state: it sees the true angles, speeds, activations,
  # fiber lengths and tendon forces (not the noisy measured angles) and drives all six muscles;
  # the tremor and voluntary drives add to its excitations.
  asmc:
    controller:
      name: asmc
      rate_hz: 1000.0
      observes: full_state
      params:
        arm: nominal
        nominal_muscle_model: thelen
        c: {r_shoulder_elev: 11.0, r_elbow_flex: 3.0}
        p_alpha: 2.0
        p_beta: 50.0
        error_boundary: 0.017453292519943295  # 1 deg
outputs:
  folder: runs/tremor_kinetic_arm26
