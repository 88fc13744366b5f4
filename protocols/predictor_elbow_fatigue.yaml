name: predictor_elbow_fatigue
description: >-
  Chapter 5's elbow tracking (25 sin(t) + 90 deg, shoulder locked, BRA against TRIlat and TRImed,
  Thelen muscles) for 300 s through a fatiguing stimulator: Ding 2007 twitch responses with
  fatigue (Ding's rates, tau_fat 127 s), 40 Hz pulses, pulse width 0-500 us through the inverse
  recruitment curve, a 20 ms electromechanical delay, a brachialis and a triceps electrode. The
  stimulated muscles lose force capacity over the run; the adaptive predictor must keep tracking.
  Variants: predictor (the default), pid.
model:
  muscle_model: thelen
  locked_joints: [r_shoulder_elev]
  initial_posture:
    units: deg
    angles: {r_shoulder_elev: 0.0, r_elbow_flex: 90.0}
  initial_activation: 0.01
simulation:
  duration: 300.0
  timestep: 0.001
  seed: 0
reference:
  r_elbow_flex:
    units: deg
    signal: {sine: {amplitude: 25.0, angular_frequency: 1.0, offset: 90.0}}
# The predictor's tremor tuning (docs/predictor.md: Delta(s) = (s+3)^4, Lambda(s) = s (s+3)^3) with
# a lower k_C (0.2): the stimulated force lags the command by the 20 ms delay and Ding's ~60 ms
# twitch, and the 5.9 and arm tunings, which assume a fast excitation, go unstable (docs/stimulation.md).
controller:
  name: predictor
  rate_hz: 1000.0
  params:
    filter_polynomial: [1, 12, 54, 108, 81]
    control_polynomial: [1, 9, 27, 27, 0]
    gamma: 400000.0
    k_c: 0.2
    h0: 0.1
  mapping:
    r_elbow_flex: {agonists: [BRA], antagonists: [TRIlat, TRImed]}
stimulation:
  model: ding2007
  fatigue: true
  frequency_hz: 40.0
  delay_ms: 20.0
  pulse_width_us: {max: 500.0, threshold: 0.0, resolution: 1.0}
  inverse_recruitment: true
  channels:
    brachialis: {muscles: {BRA: 1.0}}
    triceps: {muscles: {TRIlat: 1.0, TRImed: 1.0}}
metrics:
  settle_window: 5.0
variants:
  predictor:
    controller:
      name: predictor
      rate_hz: 1000.0
      params:
        filter_polynomial: [1, 12, 54, 108, 81]
        control_polynomial: [1, 9, 27, 27, 0]
        gamma: 400000.0
        k_c: 0.2
        h0: 0.1
      mapping:
        r_elbow_flex: {agonists: [BRA], antagonists: [TRIlat, TRImed]}
  pid:
    controller:
      name: pid
      rate_hz: 1000.0
      params: {kp: 3.0, ki: 6.0, kd: 0.15}
      mapping:
        r_elbow_flex: {agonists: [BRA], antagonists: [TRIlat, TRImed]}
outputs:
  folder: runs/predictor_elbow_fatigue
