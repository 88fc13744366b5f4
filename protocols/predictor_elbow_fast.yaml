name: predictor_elbow_fast
description: >-
  Dissertation section 5.9, Fig. 5.16: the predictor controller (same parameters) tracks 15 tanh(3 sin(5t)) + 70 deg for 300 s, a numerical-stability run; the dissertation reports mean |y_m - y| 1.81 deg, std 2.48 deg.
model:
  muscle_model: thelen
  locked_joints: [r_shoulder_elev]
  initial_posture:
    units: deg
    angles: {r_shoulder_elev: 0.0, r_elbow_flex: 70.0}
  initial_activation: 0.01
simulation:
  duration: 300.0
  timestep: 0.001
  seed: 0
reference:
  r_elbow_flex:
    units: deg
    signal: {tanh: {amplitude: 15.0, gain: 3.0, offset: 70.0, of: {sine: {amplitude: 1.0, angular_frequency: 5.0}}}}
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
variants:
  # The arm tuning (docs/predictor.md, "On the arm"): Lambda(s) = s (s+10)^3 makes the virtual
  # command a PI on tau, u = (s+10)/s tau; k_C = 1 keeps the command off its bounds; gamma and h0
  # set the prediction loop (bandwidth ~ sqrt(gamma) = 630 rad/s, k = 2 sqrt(gamma h0) = 400 1/s).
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
  folder: runs/predictor_elbow_fast
