name: tremor_postural_arm26_stim
description: >-
  The whole-arm postural tremor of tremor_postural_arm26.yaml (both joints free, shoulder 10 deg,
  elbow 90 deg, 5 Hz drive alternating flexors and extensors, slow voluntary posture loop, 0.05 deg
  sensor noise) with a stimulator between the FES controller and the muscles: Ding 2007 twitch
  responses with fatigue, 40 Hz pulse trains, pulse width 0-500 us, a 20 ms electromechanical
  delay, and four selective electrodes (an array over each biceps and triceps head; each reaches
  10 % of its neighbour head). The default controller is the arm canceller commanding the four
  electrodes, its cancelling torque on the one line the electrodes make in both directions with
  the least effort (docs/arm_canceller.md, "Through the stimulator"). Variants: none, joints.
model:
  muscle_model: thelen
  initial_posture:
    units: deg
    angles: {r_shoulder_elev: 10.0, r_elbow_flex: 90.0}
  initial_activation: excitation
simulation:
  duration: 10.0
  timestep: 0.001
  seed: 3
reference:
  r_shoulder_elev:
    units: deg
    signal: {constant: {value: 10.0}}
  r_elbow_flex:
    units: deg
    signal: {constant: {value: 90.0}}
voluntary:
  mode: hold_posture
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
# The stimulator (docs/stimulation.md): the arm canceller commands the four channels themselves
# (command kind "channel"), each a fraction of the fused tetanic force mapped to a pulse width
# through the inverse of Ding 2007's steady recruitment curve at 40 Hz.
stimulation:
  model: ding2007
  fatigue: true
  frequency_hz: 40.0
  delay_ms: 20.0
  pulse_width_us: {max: 500.0, threshold: 0.0, resolution: 1.0}
  inverse_recruitment: true
  channels:
    biceps_long: {muscles: {BIClong: 1.0, BICshort: 0.1}}
    biceps_short: {muscles: {BICshort: 1.0, BIClong: 0.1, BRA: 0.3}}
    triceps_long: {muscles: {TRIlong: 1.0, TRImed: 0.1}}
    triceps_lateral: {muscles: {TRIlat: 1.0, TRImed: 1.0, TRIlong: 0.1}}
# Default FES controller: the arm canceller in electrode space (docs/arm_canceller.md, "Through
# the stimulator"). Its path table, held activations and cancelling line were identified on this
# protocol with
#   python tools/identify_arm_path.py protocols/tremor_postural_arm26_stim.yaml --amplitude 8 --direction-deg 72
# (72 deg: the tool's least-effort cancelling line). No posture hold: the patient holds the
# posture with BIClong at 0.75 and TRIlat/TRImed at 0.7, so the electrodes keep a quarter to a
# third of their effect there, and lifting the shoulder took a mean FES of 0.97 (docs).
controller:
  name: arm_canceller
  rate_hz: 1000.0
  params:
    frequency_weights: [0.0, 1.0]
    posture_kp: [0.0]
    posture_ki: [0.0]
    cancel_direction_deg: 72.0
    held_activation: [0.066, 0.697, 0.684, 0.745, 0.066, 0.066]
    path_frequency_hz: [3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 10.0, 12.0]
    path_gain:  # rad per N m, (G_ss, G_se, G_es, G_ee): the rank-one path along the line
      - [0.00011928, 0.0003671, 0.0017906, 0.005511]
      - [0.00012783, 0.00039341, 0.0010485, 0.003227]
      - [9.237e-05, 0.00028429, 0.00065158, 0.0020053]
      - [7.3146e-05, 0.00022512, 0.00043193, 0.0013293]
      - [6.1441e-05, 0.0001891, 0.00031761, 0.00097752]
      - [5.801e-05, 0.00017854, 0.00026369, 0.00081157]
      - [4.8988e-05, 0.00015077, 0.0002209, 0.00067985]
      - [2.7452e-05, 8.4489e-05, 0.00012081, 0.00037181]
    path_phase_deg:
      - [-45.2, -45.2, -183.0, -183.0]
      - [-75.8, -75.8, -216.8, -216.8]
      - [-76.6, -76.6, -241.1, -241.1]
      - [-86.6, -86.6, -256.2, -256.2]
      - [-95.5, -95.5, -274.0, -274.0]
      - [-118.5, -118.5, -296.7, -296.7]
      - [-165.3, -165.3, -347.9, -347.9]
      - [-199.1, -199.1, -389.2, -389.2]
variants:
  none:
    controller: {name: none}
  # The same canceller with one cancelling phasor per joint (no line), its 2x2 path identified on
  # this protocol with joint probes (tools/identify_arm_path.py --variant joints): through these
  # electrodes half of its torque directions need several times the effort of the line's
  # (docs/arm_canceller.md, "Through the stimulator").
  joints:
    controller:
      name: arm_canceller
      rate_hz: 1000.0
      params:
        frequency_weights: [0.0, 1.0]
        posture_kp: [0.0]
        posture_ki: [0.0]
        held_activation: [0.066, 0.697, 0.684, 0.745, 0.066, 0.066]
        path_frequency_hz: [3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 10.0, 12.0]
        path_gain:
          - [0.0096854, 0.0036683, 0.0042661, 0.0032707]
          - [0.0030934, 0.0014354, 0.0036344, 0.0023365]
          - [0.0013072, 0.0006765, 0.0024136, 0.0014879]
          - [0.00035921, 0.00033709, 0.0018541, 0.00098085]
          - [0.00010065, 0.00019737, 0.0014097, 0.00072379]
          - [3.8008e-05, 0.00018891, 0.001331, 0.00067522]
          - [4.9457e-05, 0.00019674, 0.0010802, 0.00077865]
          - [0.00014946, 9.1916e-05, 0.0005584, 0.0003759]
        path_phase_deg:
          - [-263.1, -91.5, -341.7, -183.9]
          - [-303.6, -122.8, -353.5, -222.4]
          - [-328.7, -138.8, -378.6, -243.4]
          - [-352.6, -145.9, -391.7, -257.6]
          - [-392.2, -154.9, -406.3, -274.7]
          - [-480.0, -163.3, -449.9, -301.9]
          - [-518.7, -182.9, -479.2, -352.1]
          - [-483.6, -216.2, -556.3, -403.5]
outputs:
  folder: runs/tremor_postural_arm26_stim
