name: asmc_arm26_tracking_tight
description: >-
  Dissertation section 2.5, Fig. 2.7: protocols/asmc_arm26_tracking.yaml with the tight gains,
  C = diag(4, 40) in the text's order (elbow 4, shoulder 40, 1/s) and a 0.1 deg error boundary
  (P_alpha = 2, P_beta = 50 as before). The text's law cannot hold that layer on Arm26: inside
  it the switching term is a gain (k_hat + K_hat |u|) / Phi on s, which the muscle chain follows
  only up to k_max = Phi / 15 ms, and that is below the nominal-arm mismatch (19.8 deg at 10.5 s
  on the reachable reference; docs/asmc.md). Four additions, each needed (docs/asmc.md, "Tight
  gains"): K_hat bounded at 0.1, a proportional reaching term (q = 15 1/s), an
  equivalent-control estimate of the mismatch (8 1/s), and the backstepping's level 2 as a
  force loop (fiber state from the measured tendon forces, fiber-length gain 0.5 m/s). The same
  controller drives the Millard plant unchanged (asmc_arm26_millard.yaml). Same plant, start,
  references and nominal model as asmc_arm26_tracking; full-state observation; variant
  `reachable` (shoulder 4 + 6 sin(0.5 t) deg) as there, and `text_law`: the tight gains with
  none of the additions.
model:
  muscle_model: thelen
  initial_posture:
    units: deg
    angles: {r_shoulder_elev: 0.0, r_elbow_flex: 0.0}
  initial_activation: 0.01
simulation:
  duration: 12.566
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
  name: asmc
  rate_hz: 1000.0
  params:
    arm: nominal
    nominal_muscle_model: thelen
    c: {r_shoulder_elev: 40.0, r_elbow_flex: 4.0}
    p_alpha: 2.0
    p_beta: 50.0
    error_boundary: 0.0017453292519943296  # 0.1 deg
    # Phi / 15 ms = C eps / 0.015 s (rad/s^2)
    k_max: {r_shoulder_elev: 4.654211338651546, r_elbow_flex: 0.4654211338651546}
    big_k_max: 0.1  # (rad/s^2)/(N m): K_hat |u| is switching gain too (0.5 chatters, docs/asmc.md)
    # Not in the text (docs/asmc.md, "Tight gains"): a proportional reaching term, the
    # equivalent-control estimate of the nominal-arm mismatch, and the nominal fiber state
    # from the measured tendon forces with a 0.5 m/s fiber-length gain (level 2 a force loop).
    reaching_rate: 15.0  # 1/s
    disturbance_bandwidth: 8.0  # 1/s
    fiber_state: tendon_force
    backstepping: {fiber_length_gain: 0.5}
metrics:
  settle_window: 2.0
  settling_band: 1.0
  units: deg
variants:
  reachable:
    reference:
      r_shoulder_elev:
        units: deg
        signal: {sine: {amplitude: 6.0, angular_frequency: 0.5, offset: 4.0}}
      r_elbow_flex:
        units: deg
        signal: {sine: {amplitude: 30.0, angular_frequency: 1.0, offset: 70.0}}
  # The text's law with the tight gains (the k_max bound kept): holds the layer at 3-8 s and
  # loses the elbow from 8.8 s (docs/asmc.md).
  text_law:
    reference:
      r_shoulder_elev:
        units: deg
        signal: {sine: {amplitude: 6.0, angular_frequency: 0.5, offset: 4.0}}
      r_elbow_flex:
        units: deg
        signal: {sine: {amplitude: 30.0, angular_frequency: 1.0, offset: 70.0}}
    controller:
      name: asmc
      rate_hz: 1000.0
      params:
        arm: nominal
        nominal_muscle_model: thelen
        c: {r_shoulder_elev: 40.0, r_elbow_flex: 4.0}
        p_alpha: 2.0
        p_beta: 50.0
        error_boundary: 0.0017453292519943296  # 0.1 deg
        k_max: {r_shoulder_elev: 4.654211338651546, r_elbow_flex: 0.4654211338651546}
outputs:
  folder: runs/asmc_arm26_tracking_tight
