name: relay_elbow
description: >-
  The example plug-in `relay` (package fes_bench_relay, installed beside fes-bench) holding the
  elbow at 70 deg with the shoulder locked: a bang-bang FES controller with 1 deg hysteresis
  switching +-0.05 about the 0.1 that holds the forearm (about 3 deg RMS limit cycle).
model:
  muscle_model: thelen
  locked_joints: [r_shoulder_elev]
  initial_posture:
    units: deg
    angles: {r_shoulder_elev: 0.0, r_elbow_flex: 60.0}
simulation:
  duration: 2.0
  timestep: 0.001
reference:
  r_elbow_flex:
    units: deg
    signal: {constant: {value: 70.0}}
controller:
  name: relay
  rate_hz: 100.0
  params:
    level: 0.05
    band: 0.0175
    feedforward: 0.1
  mapping:
    r_elbow_flex: {agonists: [BRA, BICshort], antagonists: [TRIlat, TRImed]}
outputs:
  folder: runs/relay_elbow
