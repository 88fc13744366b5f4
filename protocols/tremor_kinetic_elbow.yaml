name: tremor_kinetic_elbow
description: >-
  Kinetic tremor at the elbow: the patient moves the forearm slowly (0.2 Hz, 90 +- 20 deg, shoulder
  locked) with feed-forward holding excitations along the intended trajectory and a slow voluntary
  loop (PD, 100 ms delay), while a 5 Hz oscillatory drive alternates between flexors and extensors.
  The FES controller tracks the intended trajectory from the measured angle only; it must remove the
  tremor and keep the voluntary motion. Variants: none, pid (and the adaptive controllers).
model:
  muscle_model: thelen
  locked_joints: [r_shoulder_elev]
  initial_posture:
    units: deg
    angles: {r_shoulder_elev: 0.0, r_elbow_flex: 90.0}
  initial_activation: excitation
simulation:
  duration: 10.0
  timestep: 0.001
  seed: 2
reference:
  r_elbow_flex:
    units: deg
    signal: {sine: {amplitude: 20.0, frequency_hz: 0.2, offset: 90.0}}
voluntary:
  mode: hold_posture
  target:
    r_elbow_flex:
      units: deg
      signal: {sine: {amplitude: 20.0, frequency_hz: 0.2, offset: 90.0}}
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
controller:
  name: pid
  rate_hz: 1000.0
  params: {kp: 3.0, ki: 6.0, kd: 0.15}
  mapping:
    r_elbow_flex: {agonists: [BRA, BIClong, BICshort], antagonists: [TRIlat, TRImed, TRIlong]}
variants:
  none:
    controller: {name: none}
  pid:
    controller:
      name: pid
      rate_hz: 1000.0
      params: {kp: 3.0, ki: 6.0, kd: 0.15}
      mapping:
        r_elbow_flex: {agonists: [BRA, BIClong, BICshort], antagonists: [TRIlat, TRImed, TRIlong]}
outputs:
  folder: runs/tremor_kinetic_elbow
