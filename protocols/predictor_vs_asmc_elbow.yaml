name: predictor_vs_asmc_elbow
description: >-
  Dissertation Fig. 5.18: the elbow (shoulder locked, Thelen Arm26) tracks -35 cos(pi t) + 70 deg
  from rest on the reference. Default: the chapter-5 predictor with the section-5.9 parameters
  (measures the elbow angle only; BRA against TRIlat/TRImed). Variants: `asmc`, the chapter-2
  adaptive sliding-mode chain (full state: angles, speeds, activations, fiber lengths; ASMC +
  GRG force distribution + backstepping to all six excitations, section 2.5's gains), and
  `tuned`, the predictor with the arm tuning of predictor_elbow_sine. Same plant for all.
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
  asmc:
    controller: {name: asmc, rate_hz: 1000.0, params: {}}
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
