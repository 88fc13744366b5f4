name: predictor_arm26_mimo
description: >-
  Beyond the dissertation: the chapter-6 MIMO adaptive predictor-based output-feedback controller
  on the 2-DOF Arm26 with all six muscles, from the two measured joint angles only, tracking the
  chapter-2 references (shoulder 30 + 20 sin(0.5 t) deg, elbow 70 + 30 sin(t) deg). These are
  infeasible for this arm: the muscles cannot hold the shoulder above ~28 deg at elbow 70 deg
  (~16 deg at elbow 100 deg; fes_bench.feasibility), so it cannot follow whatever the controller. The
  `reachable` variant (shoulder 5 + 8 sin(0.5 t) deg) is where the controller is measured.
  One signed virtual command per joint: shoulder BIClong (Arm26's only shoulder elevator above
  ~7 deg) against TRIlong, elbow BRA and BICshort against TRIlat and TRImed. BIClong also flexes
  the elbow strongly (27 N m against its 13 N m at the shoulder, full activation at 5/70 deg), and
  through the arm's inertia a pure BIClong command first accelerates the shoulder downwards; the
  decoupling matrix F(t) = [[1, 0], [1, 1]] (beta bounds below) makes the elbow's channel cancel the
  shoulder command's elbow moment, so that the shoulder channel is a shoulder moment.
  Tuning (docs/predictor.md, "On the arm"): Delta(s) = (s+5)^4, Lambda(s) = s (s+5)^3, k_C = 1
  (shoulder) and 0.3 (elbow; the forearm is ~5 times lighter), gamma = 4e5, h0 = 0.1.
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
    filter_polynomial: [1, 20, 150, 500, 625]
    control_polynomial: [1, 15, 75, 125, 0]
    gamma: 400000.0
    k_c: [1.0, 0.3]
    h0: 0.1
    # beta per output: [shoulder-command block | elbow-command block], relative degree 4 (first
    # three entries fixed at 0). F uses the ratios of the last entries: the diagonal is fixed at
    # 1, the shoulder row's cross term at 0 +- 0.1 (the elbow muscles barely load the shoulder),
    # the elbow row's at 1 +- 0.25 (BIClong's elbow moment over the elbow command's: 0.75 / 1.2
    # for the flexors / extensors at 5/70 deg, 0.69-1.23 along the reachable task's reference).
    beta_min: [[0, 0, 0, 1, 0, 0, 0, -0.1], [0, 0, 0, 0.75, 0, 0, 0, 1]]
    beta_max: [[0, 0, 0, 1, 0, 0, 0, 0.1], [0, 0, 0, 1.25, 0, 0, 0, 1]]
    beta_0: [[0, 0, 0, 1, 0, 0, 0, 0], [0, 0, 0, 1, 0, 0, 0, 1]]
  mapping:
    r_shoulder_elev: {agonists: [BIClong], antagonists: [TRIlong]}
    r_elbow_flex: {agonists: [BRA, BICshort], antagonists: [TRIlat, TRImed]}
variants:
  reachable:
    model:
      muscle_model: thelen
      initial_posture:
        units: deg
        angles: {r_shoulder_elev: 5.0, r_elbow_flex: 70.0}
      initial_activation: 0.01
    reference:
      r_shoulder_elev:
        units: deg
        signal: {sine: {amplitude: 8.0, angular_frequency: 0.5, offset: 5.0}}
      r_elbow_flex:
        units: deg
        signal: {sine: {amplitude: 30.0, angular_frequency: 1.0, offset: 70.0}}
outputs:
  folder: runs/predictor_arm26_mimo
