name: asmc_two_link_torque
description: >-
  Dissertation section 2.2.3: the torque-driven two-link arm of eq. 2.1 under the ASMC of
  eq. 2.17. The plant is the MuJoCo Arm26 skeleton with a motor per joint (no muscles) and its
  bodies set to Table 2.1's physical parameters (m2 = 1.87 kg, l_CD = 0.18 m, I2 = 0.013 kg m^2;
  m1 = 1.53 kg, l_AB = 0.14 m, I1 = 0.02 kg m^2; l_BD is Arm26's 0.2904 m against Table 2.1's
  0.29). The inertias are set about each joint's own flexion axis (Arm26's axes are a few degrees
  off z): Izz = (I - Ixx ax^2 - Iyy ay^2) / az^2 with Arm26's Ixx, Iyy kept. The controller's model
  is Table 2.1's nominal arm. C = diag(7, 7), P_alpha = P_beta = 100, eps = 1 deg; reference
  shoulder 30 + 20 sin(0.5 t) deg, elbow 70 + 30 sin(t) deg, from rest hanging (q = 0). The
  joint commands are torques in N m.
model:
  actuation: torque
  initial_posture:
    units: deg
    angles: {r_shoulder_elev: 0.0, r_elbow_flex: 0.0}
  bodies:
    r_humerus:
      mass: 1.87
      mass_center: [0.0, -0.18, 0.0]
      inertia: [0.01481, 0.004551, 0.0129937, 0.0, 0.0, 0.0]
    r_ulna_radius_hand:
      mass: 1.53
      mass_center: [0.0, -0.14, 0.0]
      inertia: [0.019281, 0.001571, 0.0200265, 0.0, 0.0, 0.0]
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
  name: asmc_torque
  rate_hz: 1000.0
  params:
    arm: nominal
    c: {r_shoulder_elev: 7.0, r_elbow_flex: 7.0}
    p_alpha: 100.0
    p_beta: 100.0
    error_boundary: 0.017453292519943295
metrics:
  settle_window: 1.5
  settling_band: 1.0
  units: deg
outputs:
  folder: runs/asmc_two_link_torque
