name: cmc_arm26_tutorial
description: >-
  OpenSim's Computed Muscle Control tutorial (opensim-models Tutorials/Computed_Muscle_Control)
  on Arm26: track the elbow flexion from about 0 to 90 deg in 1 s (shoulder near 0) of
  arm26_cmc_tutorial_kinematics.mot, low-passed at 6 Hz, with CMC's settings (kp 100, kv 20,
  0.010 s window, excitations in [0.02, 1] as the tutorial's control constraints). Simulation
  time is the file's time: the run starts at the file's first frame (OpenSim's CMC also starts
  there, spending its first 0.03 s on an initial control) and ends at t = 1.0 s. The initial
  posture and speeds are the filtered reference at t = 0; the initial activations are a static
  optimisation at t = 0 with the muscles in equilibrium (fes_bench.controllers.cmc.initial_activations,
  rounded to 4 decimals).
model:
  muscle_model: thelen
  initial_posture:
    units: deg
    angles: {r_shoulder_elev: -0.034411, r_elbow_flex: -0.127438}
    speeds: {r_shoulder_elev: -0.241468, r_elbow_flex: 11.549654}
  initial_activation: {TRIlong: 0.0493, TRIlat: 0.0258, TRImed: 0.0240, BIClong: 0.0200, BICshort: 0.0200,
                       BRA: 0.0200}
simulation:
  duration: 1.0
  timestep: 0.001
  seed: 0
reference:
  r_shoulder_elev:
    units: deg
    signal: {csv: {path: data/arm26_cmc_tutorial_kinematics.mot, column: r_shoulder_elev, lowpass_hz: 6.0}}
  r_elbow_flex:
    units: deg
    signal: {csv: {path: data/arm26_cmc_tutorial_kinematics.mot, column: r_elbow_flex, lowpass_hz: 6.0}}
controller:
  name: cmc
  rate_hz: 100.0
  params: {cmc_time_window: 0.01, kp: 100.0, kv: 20.0, min_excitation: 0.02, max_excitation: 1.0}
sensors: {}
excitation:
  baseline: 0.0
outputs:
  folder: runs/cmc_arm26_tutorial
