name: opensim_elbow_slow_millard
description: >-
  OpenSim 4.6 forward case (tests/data/forward_elbow_slow_millard_opensim.csv): shoulder locked at 0,
  elbow from 60 deg at rest, gravity, prescribed excitations BRA 0.30 + 0.20 sin(2 pi 0.5 t),
  TRIlat/TRImed 0.12, TRIlong/BIClong/BICshort 0.05; activations start at the excitations,
  fibers at static equilibrium; 4 s. Compare with
  fes-bench compare runs/opensim_elbow_slow_millard tests/data/forward_elbow_slow_millard_opensim.csv
model:
  arm: arm26
  muscle_model: millard
  locked_joints: [r_shoulder_elev]
  initial_posture:
    units: deg
    angles: {r_shoulder_elev: 0.0, r_elbow_flex: 60.0}
  initial_activation: excitation
simulation:
  duration: 4.0
  timestep: 0.001
  seed: 0
controller:
  name: open_loop
  params:
    excitations:
      BRA: {sine: {offset: 0.30, amplitude: 0.20, frequency_hz: 0.5}}
      TRIlat: {constant: {value: 0.12}}
      TRImed: {constant: {value: 0.12}}
      TRIlong: {constant: {value: 0.05}}
      BIClong: {constant: {value: 0.05}}
      BICshort: {constant: {value: 0.05}}
outputs:
  folder: runs/opensim_elbow_slow_millard
