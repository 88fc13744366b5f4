name: asmc_arm26_tracking
description: >-
  Dissertation section 2.5: the chapter-2 chain (ASMC eq. 2.17 -> GRG force distribution ->
  backstepping levels 2-3) drives Arm26's six Thelen muscles through their excitations only and
  tracks shoulder 30 + 20 sin(0.5 t) deg, elbow 70 + 30 sin(t) deg from rest hanging (alpha(0) = 0,
  activations at Arm26's floor 0.01 for the text's a(0) = 0, fibers in equilibrium). Gains of
  section 2.5 by the author's reading: C = diag(3, 11) in the text's order (elbow, shoulder), so
  elbow 3, shoulder 11 (1/s); P_alpha = 2, P_beta = 50; error boundary 1 deg. The controller's
  model: Table 2.1's nominal arm, Arm26's nominal Thelen muscles and its own moment-arm geometry.
  The controller observes the full state (angles, speeds, activations, fiber lengths, tendon
  forces). The chapter-2 shoulder reference is statically infeasible for Arm26's muscles above
  ~25 deg (LP in tests/fes_bench/controllers/test_asmc_arm.py: gravity and inertia beat the
  shoulder flexors on 63 % of the trajectory); variant `reachable` keeps the elbow and tracks
  shoulder 4 + 6 sin(0.5 t) deg (LP margin >= 2.8 N m along the whole trajectory, force-velocity
  and inertia included; >= 0.77 N m on Millard muscles, so asmc_arm26_millard shares it);
  variant `cmc` is OpenSim-style CMC on the reachable references.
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
    c: {r_shoulder_elev: 11.0, r_elbow_flex: 3.0}
    p_alpha: 2.0
    p_beta: 50.0
    error_boundary: 0.017453292519943295  # 1 deg
metrics:
  settle_window: 2.0
  settling_band: 1.5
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
  # OpenSim-style CMC (protocols/cmc_arm26_tutorial.yaml's settings) on the reachable references.
  cmc:
    reference:
      r_shoulder_elev:
        units: deg
        signal: {sine: {amplitude: 6.0, angular_frequency: 0.5, offset: 4.0}}
      r_elbow_flex:
        units: deg
        signal: {sine: {amplitude: 30.0, angular_frequency: 1.0, offset: 70.0}}
    controller:
      name: cmc
      rate_hz: 100.0
      params: {cmc_time_window: 0.01, kp: 100.0, kv: 20.0, min_excitation: 0.02, max_excitation: 1.0}
outputs:
  folder: runs/asmc_arm26_tracking
