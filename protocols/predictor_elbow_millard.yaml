name: predictor_elbow_millard
description: >-
  Dissertation section 5.9, Fig. 5.17: the same controller, no retuning, on a Millard plant with
  modified parameters (TRIlat/TRImed/BRA max isometric force 500/500/1100 N, tendon slack
  0.1/0.1/0.09 m, optimal fiber 0.08/0.08/0.05 m), reference -20 tanh(3 sin(5t)) + 100 deg. With
  these muscles the elbow cannot be held above 99 deg (fes_bench.feasibility: full BRA, net of the
  triceps' passive pull, gives 2.36 N m against 2.69 N m of gravity at 100 deg), so the upper half
  of this reference is unreachable; the `reachable` variant moves it to 55-95 deg, the
  `all_flexors` variant gives the same controller every elbow muscle (BIClong, BICshort and
  TRIlong too).
model:
  muscle_model: millard
  muscles:
    TRIlat: {max_isometric_force: 500.0, tendon_slack_length: 0.1, optimal_fiber_length: 0.08}
    TRImed: {max_isometric_force: 500.0, tendon_slack_length: 0.1, optimal_fiber_length: 0.08}
    BRA: {max_isometric_force: 1100.0, tendon_slack_length: 0.09, optimal_fiber_length: 0.05}
  locked_joints: [r_shoulder_elev]
  initial_posture:
    units: deg
    angles: {r_shoulder_elev: 0.0, r_elbow_flex: 100.0}
  initial_activation: 0.01
simulation:
  duration: 10.0
  timestep: 0.001
  seed: 0
reference:
  r_elbow_flex:
    units: deg
    signal: {tanh: {amplitude: -20.0, gain: 3.0, offset: 100.0, of: {sine: {amplitude: 1.0, angular_frequency: 5.0}}}}
controller:
  name: predictor
  rate_hz: 1000.0
  params:
    filter_polynomial: [1, 40, 600, 4000, 10000]
    control_polynomial: [1, 4.0, 5.31, 2.34, 0.0]
    gamma: 500000.0
    k_c: 100.0
    # h0 is not printed in section 5.9; 1e-3 gives k(t) ~ 2 sqrt(gamma h0) ~ 45 1/s (docs/predictor.md)
    h0: 0.001
    alpha_min: [-100, -100, -100, -100]
    alpha_max: [100, 100, 100, 100]
    alpha_0: [-4, 6, -4, 1]
    beta_min: [0, 0, 0, -100]
    beta_max: [0, 0, 0, 100]
    beta_0: [0, 0, 0, 1]
    sigma_min: -30.0
    sigma_max: 30.0
    sigma_0: 0.0
    u_max: 1.0
  mapping:
    r_elbow_flex: {agonists: [BRA], antagonists: [TRIlat, TRImed]}
variants:
  # Static capacity allows 0-99 deg: the same square-ish wave, 55-95 deg, same controller.
  reachable:
    model:
      muscle_model: millard
      muscles:
        TRIlat: {max_isometric_force: 500.0, tendon_slack_length: 0.1, optimal_fiber_length: 0.08}
        TRImed: {max_isometric_force: 500.0, tendon_slack_length: 0.1, optimal_fiber_length: 0.08}
        BRA: {max_isometric_force: 1100.0, tendon_slack_length: 0.09, optimal_fiber_length: 0.05}
      locked_joints: [r_shoulder_elev]
      initial_posture:
        units: deg
        angles: {r_shoulder_elev: 0.0, r_elbow_flex: 75.0}
      initial_activation: 0.01
    reference:
      r_elbow_flex:
        units: deg
        signal: {tanh: {amplitude: -20.0, gain: 3.0, offset: 75.0, of: {sine: {amplitude: 1.0, angular_frequency: 5.0}}}}
  # The same controller, not retuned, given every muscle that crosses the elbow: all three
  # flexors (BRA, BIClong, BICshort) as its agonist group, so the forearm can be held up to the
  # reference's 120 deg, and all three triceps heads (TRIlong too: with the shoulder locked it
  # acts on the elbow only) as its antagonists, so the down-swings are as fast as the rises.
  all_flexors:
    controller:
      name: predictor
      rate_hz: 1000.0
      params:
        filter_polynomial: [1, 40, 600, 4000, 10000]
        control_polynomial: [1, 4.0, 5.31, 2.34, 0.0]
        gamma: 500000.0
        k_c: 100.0
        h0: 0.001
        alpha_min: [-100, -100, -100, -100]
        alpha_max: [100, 100, 100, 100]
        alpha_0: [-4, 6, -4, 1]
        beta_min: [0, 0, 0, -100]
        beta_max: [0, 0, 0, 100]
        beta_0: [0, 0, 0, 1]
        sigma_min: -30.0
        sigma_max: 30.0
        sigma_0: 0.0
        u_max: 1.0
      mapping:
        r_elbow_flex: {agonists: [BRA, BIClong, BICshort], antagonists: [TRIlat, TRImed, TRIlong]}
  # The Thelen-tuned controller of predictor_elbow_sine's `tuned` variant, not retuned.
  tuned:
    controller:
      name: predictor
      rate_hz: 1000.0
      params:
        filter_polynomial: [1, 40, 600, 4000, 10000]
        control_polynomial: [1, 30, 300, 1000, 0]
        gamma: 400000.0
        k_c: 1.0
        h0: 0.1
      mapping:
        r_elbow_flex: {agonists: [BRA], antagonists: [TRIlat, TRImed]}
outputs:
  folder: runs/predictor_elbow_millard
