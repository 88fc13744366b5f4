name: tremor_postural_elbow_stim
description: >-
  The postural elbow tremor of tremor_postural_elbow.yaml (5 Hz oscillatory drive, shoulder
  locked, slow voluntary posture loop, 0.05 deg sensor noise) with a realistic stimulator
  between the FES controller and the muscles: Ding 2007 twitch responses with fatigue, 40 Hz
  pulse trains, pulse width 0-500 us updated once per pulse, a 20 ms electromechanical delay, a
  biceps electrode (BIClong, BICshort) that also recruits BRA at 0.3 and a triceps electrode
  (TRIlong, TRIlat, TRImed). The default controller is the tremor canceller (WFLC frequency
  tracking + filtered-x LMS through the identified actuation lag, docs/tremor_canceller.md).
  Variants: none, canceller, pid, predictor, predictor_5_9, asmc.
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
  seed: 1
reference:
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
# The headline FES controller: the feed-forward tremor canceller (docs/tremor_canceller.md): a
# WFLC tracks the tremor's frequency, filtered-x LMS adapts the cancelling sinusoid through the
# secondary path (command -> measured angle) identified offline on this protocol (the controller's
# default path_* table). The other controllers are variants (fes-bench run --variant NAME).
controller:
  name: tremor_canceller
  rate_hz: 1000.0
  params:
    initial_frequency_hz: 6.0
    highpass_hz: 2.0
    lowpass_hz: 15.0
    weight_time: 0.05
    frequency_time: 0.5
    adaptation_time: 0.8
    u_max: 0.6
    balance: 0.15  # the biceps electrode is the stronger (docs/tremor_canceller.md, "Balance")
  mapping:
    r_elbow_flex: {agonists: [BRA, BIClong, BICshort], antagonists: [TRIlat, TRImed, TRIlong]}
# The stimulator (docs/stimulation.md): each channel's command is the weighted mean of the FES
# excitations the controller asks of its muscles, mapped to a pulse width through the inverse of
# Ding 2007's steady recruitment curve at 40 Hz.
stimulation:
  model: ding2007
  fatigue: true
  frequency_hz: 40.0
  delay_ms: 20.0
  pulse_width_us: {max: 500.0, threshold: 0.0, resolution: 1.0}
  inverse_recruitment: true
  channels:
    biceps: {muscles: {BIClong: 1.0, BICshort: 1.0, BRA: 0.3}}
    triceps: {muscles: {TRIlong: 1.0, TRIlat: 1.0, TRImed: 1.0}}
metrics:
  settle_window: 1.0
  tremor_band_hz: [3.0, 12.0]
variants:
  none:
    controller: {name: none}
  # The default controller as a variant, for side-by-side comparisons (docs/tremor_canceller.md).
  canceller:
    controller:
      name: tremor_canceller
      rate_hz: 1000.0
      params:
        initial_frequency_hz: 6.0
        highpass_hz: 2.0
        lowpass_hz: 15.0
        weight_time: 0.05
        frequency_time: 0.5
        adaptation_time: 0.8
        u_max: 0.6
        balance: 0.15
      mapping:
        r_elbow_flex: {agonists: [BRA, BIClong, BICshort], antagonists: [TRIlat, TRImed, TRIlong]}
  pid:
    controller:
      name: pid
      rate_hz: 1000.0
      params: {kp: 3.0, ki: 6.0, kd: 0.15}
      mapping:
        r_elbow_flex: {agonists: [BRA, BIClong, BICshort], antagonists: [TRIlat, TRImed, TRIlong]}
  # The predictor tuned for tremor (docs/predictor.md, "Tremor suppression"): Delta(s) = (s+3)^4,
  # Lambda(s) = s (s+3)^3 (u = (s+3)/s tau), k_C = 0.35, gamma = 4e5, h0 = 0.1; reference: the task
  # trajectory (the protocol's reference block).
  predictor:
    controller:
      name: predictor
      rate_hz: 1000.0
      params:
        filter_polynomial: [1, 12, 54, 108, 81]
        control_polynomial: [1, 9, 27, 27, 0]
        gamma: 400000.0
        k_c: 0.35
        h0: 0.1
      mapping:
        r_elbow_flex: {agonists: [BRA, BIClong, BICshort], antagonists: [TRIlat, TRImed, TRIlong]}
  # Section 5.9's parameters unchanged (k_C = 100: bang-bang), for comparison.
  predictor_5_9:
    controller:
      name: predictor
      rate_hz: 1000.0
      params:
        filter_polynomial: [1, 40, 600, 4000, 10000]
        control_polynomial: [1, 4.0, 5.31, 2.34, 0.0]
        gamma: 500000.0
        k_c: 100.0
        h0: 0.001
      mapping:
        r_elbow_flex: {agonists: [BRA, BIClong, BICshort], antagonists: [TRIlat, TRImed, TRIlong]}
  # The chapter-2 chain (ASMC -> GRG -> backstepping, docs/asmc.md) on the elbow row of eq. 2.1
  # (shoulder locked), section 2.5's elbow gains. Full state: it sees the true angles, speeds,
  # activations, fiber lengths and tendon forces (not the noisy measured angle) and drives all
  # six muscles; the tremor and voluntary drives add to its excitations.
  asmc:
    controller:
      name: asmc
      rate_hz: 1000.0
      observes: full_state
      params:
        arm: nominal
        nominal_muscle_model: thelen
        c: {r_elbow_flex: 3.0}
        p_alpha: 2.0
        p_beta: 50.0
        error_boundary: 0.017453292519943295  # 1 deg
outputs:
  folder: runs/tremor_postural_elbow_stim
