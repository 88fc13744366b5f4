name: predictor_arm26_mimo
description: >-
  Beyond the dissertation: the chapter-6 MIMO adaptive predictor-based output-feedback controller
  on the 2-DOF Arm26 with all six muscles, tracking the chapter-2 references (shoulder
  30 + 20 sin(0.5 t) deg, elbow 70 + 30 sin(t) deg) from the two measured joint angles only. One
  signed virtual command per joint: shoulder BIClong (Arm26's only shoulder elevator above ~8 deg)
  against TRIlong and BICshort (which depresses the shoulder above ~8 deg in Arm26), elbow BRA
  against TRIlat/TRImed; the biarticular BIClong, BICshort and TRIlong couple the joints, which the
  decoupling matrix F(t) handles.
model:
  muscle_model: thelen
  initial_posture:
    units: deg
    angles: {r_shoulder_elev: 30.0, r_elbow_flex: 70.0}
  initial_activation: 0.01
simulation:
  duration: 20.0
  timestep: 0.001
  seed: 0
reference:
  r_shoulder_elev:
    units: deg
    signal: {sine: {amplitude: 20.0, angular_frequency: 0.5, offset: 30.0}}
  r_elbow_flex:
    units: deg
    signal: {sine: {amplitude: 30.0, angular_frequency: 1.0, offset: 70.0}}
controller:
  name: predictor_mimo
  rate_hz: 1000.0
  params:
    filter_polynomial: [1, 40, 600, 4000, 10000]
    control_polynomial: [1, 4.0, 5.31, 2.34, 0.0]
    gamma: 500000.0
    k_c: 1.0
    h0: 0.001
    alpha_0: [-4, 6, -4, 1]
    # beta per output: [input 1 block | input 2 block], relative degree 4 (first three fixed at 0);
    # the diagonal high-frequency gains stay positive (the mapping makes a positive command
    # rotate its joint positively), the cross terms take either sign.
    beta_min: [[0, 0, 0, 0.05, 0, 0, 0, -100], [0, 0, 0, -100, 0, 0, 0, 0.05]]
    beta_max: [[0, 0, 0, 100, 0, 0, 0, 100], [0, 0, 0, 100, 0, 0, 0, 100]]
    beta_0: [[0, 0, 0, 1, 0, 0, 0, 0], [0, 0, 0, 0, 0, 0, 0, 1]]
    sigma_min: -30.0
    sigma_max: 30.0
    u_max: 1.0
  mapping:
    r_shoulder_elev: {agonists: [BIClong], antagonists: [TRIlong, BICshort]}
    r_elbow_flex: {agonists: [BRA], antagonists: [TRIlat, TRImed]}
outputs:
  folder: runs/predictor_arm26_mimo
