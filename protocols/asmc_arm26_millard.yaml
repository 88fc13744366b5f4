name: asmc_arm26_millard
description: >-
  protocols/asmc_arm26_tracking_tight.yaml on a plant with Millard (2012) muscles (Arm26's F0, l0,
  lTs, alpha0, vmax and time constants; OpenSim's Millard defaults for the rest), the tight
  controller unchanged: its nominal muscles stay Arm26's Thelen ones (nominal_muscle_model:
  thelen says so explicitly), its arm Table 2.1's nominal one, full-state observation. Variant
  `reachable`: the same on shoulder 4 + 6 sin(0.5 t) deg, asmc_arm26_tracking's (LP margin
  >= 0.77 N m on the Millard plant; the earlier 5 + 8 sin(0.5 t) falls 0.23 N m short of the
  shoulder's need at elbow 100 deg with the fitted wraps). Variant `force_feedback` (reachable
  references): section 2.5's gains with the nominal fiber state taken from the measured tendon
  forces (fiber_state: tendon_force) and a 10x fiber-length gain (0.5 m/s), the changes that
  make the Thelen backstepping follow a Millard muscle (docs/asmc.md, "On the MuJoCo arm").
model:
  muscle_model: millard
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
  settling_band: 3.0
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
  force_feedback:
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
        c: {r_shoulder_elev: 11.0, r_elbow_flex: 3.0}
        p_alpha: 2.0
        p_beta: 50.0
        error_boundary: 0.017453292519943295  # 1 deg
        fiber_state: tendon_force
        backstepping: {fiber_length_gain: 0.5}
  # One controller for both plants (bar 3's "controller unchanged"): section 2.5's shoulder gain,
  # the elbow C = 4 of Fig. 2.7's gains, eps = 1 deg, the nominal fiber state taken from the
  # measured tendon forces, a 0.5 m/s fiber-length gain and the equivalent-control estimate of
  # asmc_arm26_tracking_tight (docs/asmc.md, "On the MuJoCo arm"). The same block in
  # asmc_arm26_tracking.yaml (Thelen) and asmc_arm26_millard.yaml (Millard).
  plant_agnostic:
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
        c: {r_shoulder_elev: 11.0, r_elbow_flex: 4.0}
        p_alpha: 2.0
        p_beta: 50.0
        error_boundary: 0.017453292519943295  # 1 deg
        fiber_state: tendon_force
        backstepping: {fiber_length_gain: 0.5}
        disturbance_bandwidth: 2.0  # 1/s, the equivalent-control estimate (docs/asmc.md)
outputs:
  folder: runs/asmc_arm26_millard
