name: asmc_arm26_tracking_tight
description: >-
  Dissertation section 2.5, Fig. 2.7: protocols/asmc_arm26_tracking.yaml with the tight gains,
  C = diag(4, 40) in the text's order (elbow 4, shoulder 40, 1/s) and a 0.1 deg error boundary
  (P_alpha = 2, P_beta = 50 as before). Tuned within the structure: the projection bound of k_hat
  is k_max = Phi / tau_m with Phi = C eps the boundary layer and tau_m = 15 ms the muscles'
  force-tracking time (the layer's loop gain k_hat / Phi must stay below what the muscle chain
  follows: with the default Phi / dt the elbow gain reaches 700 1/s and the excitations go
  bang-bang, 16.6 deg errors; tau_m = 10 ms still chatters, 12 deg; measured in docs/asmc.md).
  No k_max holds the 0.1 deg layer against the Table 2.1 nominal arm's mismatch over the whole
  period (19.8 deg at 10.5 s on the reachable reference), so the ASMC adds an equivalent-control
  estimate of that mismatch (disturbance_bandwidth 2 1/s, the low-pass filtered switching term;
  0.5-6 1/s all hold bar 2's 1 deg). Same plant, start, references and nominal model;
  full-state observation; variant `reachable` (shoulder 4 + 6 sin(0.5 t) deg) as in
  asmc_arm26_tracking.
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
    # equivalent-control estimate of the nominal-arm mismatch (not in the text; docs/asmc.md)
    disturbance_bandwidth: 2.0  # 1/s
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
outputs:
  folder: runs/asmc_arm26_tracking_tight
