name: pid_elbow_sine
description: >-
  Baseline PID on the measured elbow angle tracking 25 sin(t) + 90 deg (shoulder locked), one
  signed command split into BRA (flexion) against TRIlat/TRImed (extension), as in
  dissertation section 5.9. An honest baseline figure for the adaptive controllers.
model:
  muscle_model: thelen
  locked_joints: [r_shoulder_elev]
  initial_posture:
    units: deg
    angles: {r_shoulder_elev: 0.0, r_elbow_flex: 90.0}
  initial_activation: 0.05
simulation:
  duration: 10.0
  timestep: 0.001
  seed: 0
reference:
  r_elbow_flex:
    units: deg
    signal: {sine: {amplitude: 25.0, angular_frequency: 1.0, offset: 90.0}}
controller:
  name: pid
  rate_hz: 1000.0
  params: {kp: 3.0, ki: 6.0, kd: 0.15, derivative_filter_time: 0.01}
  mapping:
    r_elbow_flex: {agonists: [BRA], antagonists: [TRIlat, TRImed]}
excitation:
  baseline: 0.0
outputs:
  folder: runs/pid_elbow_sine
