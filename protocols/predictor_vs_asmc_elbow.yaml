name: predictor_vs_asmc_elbow
description: >-
  Dissertation Fig. 5.18: the elbow (shoulder locked at 0, Thelen Arm26) tracks -35 cos(pi t) + 70
  deg from rest on the reference, both controllers on the same plant. Default: the chapter-2
  chain (ASMC eq. 2.17 on the elbow row of eq. 2.1 with the shoulder locked, GRG force
  distribution, backstepping to all six excitations), section 2.5's elbow gains (C = 3 1/s,
  P_alpha = 2, P_beta = 50, error boundary 1 deg), Table 2.1's nominal arm and Arm26's nominal
  Thelen muscles; it observes the full state (angles, speeds, activations, fiber lengths, tendon
  forces). Variant `predictor`: the chapter-5 adaptive predictor with section 5.9's parameters
  (protocols/predictor_elbow_sine.yaml; measures the elbow angle only, BRA against TRIlat/TRImed);
  variant `tuned`: the predictor with the arm tuning of predictor_elbow_sine. Settling band 1 deg.
model:
  muscle_model: thelen
  locked_joints: [r_shoulder_elev]
  initial_posture:
    units: deg
    angles: {r_shoulder_elev: 0.0, r_elbow_flex: 35.0}
  initial_activation: 0.01
simulation:
  duration: 10.0
  timestep: 0.001
  seed: 0
reference:
  r_elbow_flex:
    units: deg
    signal: {cosine: {amplitude: -35.0, angular_frequency: 3.141592653589793, offset: 70.0}}
controller:
  name: asmc
  rate_hz: 1000.0
  params:
    arm: nominal
    nominal_muscle_model: thelen
    c: {r_elbow_flex: 3.0}
    p_alpha: 2.0
    p_beta: 50.0
    error_boundary: 0.017453292519943295  # 1 deg
metrics:
  settle_window: 2.0
  settling_band: 1.0
  units: deg
variants:
  predictor:
    controller:
      name: predictor
      rate_hz: 1000.0
      params:
        filter_polynomial: [1, 40, 600, 4000, 10000]
        control_polynomial: [1, 4.0, 5.31, 2.34, 0.0]
        gamma: 500000.0
        k_c: 100.0
        # h0 is not printed in section 5.9; 1e-3 gives k(t) ~ 2 sqrt(gamma h0) ~ 45 1/s (docs/predictor.md)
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
      mapping:
        r_elbow_flex: {agonists: [BRA], antagonists: [TRIlat, TRImed]}
  tuned:
    controller:
      name: predictor
      rate_hz: 1000.0
      params:
        filter_polynomial: [1, 40, 600, 4000, 10000]
        control_polynomial: [1, 30, 300, 1000, 0]
        gamma: 400000.0
        k_c: 1.0
        h0: 0.1
      mapping:
        r_elbow_flex: {agonists: [BRA], antagonists: [TRIlat, TRImed]}
outputs:
  folder: runs/predictor_vs_asmc_elbow
