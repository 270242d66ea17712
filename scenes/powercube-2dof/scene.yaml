# Schunk PowerCube arm reduced to its 2nd and 3rd joints: a 2-link planar arm in a vertical plane
# (paper: Fehr et al., "Modeling, Simulation, and Vision-/MPC-Based Control of a PowerCube Serial
# Robot", Section 3.1). SI units. Angles from the vertical, q = [alpha, beta] (eq. 11).
#
# NOTE: every robot value below is an ASSUMPTION taken from the paper and the data sheets until it
# is identified on the real hardware (link COMs at half length, inertias incl. reflected rotor,
# friction constants of eq. 3, motor constants).
name: powercube-2dof
description: PowerCube PR 90 joints B and C as a planar 2-link arm, default simulated plant

robot:
  l0: 0.30          # base to shoulder [m]
  l1: 0.35          # link 1 [m]
  l2: 0.4136        # link 2, elbow to tool centre point [m]
  m1: 4.0           # [kg]
  m2: 3.0           # [kg]
  J1: 0.35          # about the link COM, incl. reflected rotor [kg m^2]
  J2: 0.30          # [kg m^2]
  g: 9.81           # [m/s^2]
  gear_ratio: [160, 160]          # R1 = R2 (Harmonic Drive)
  motor_constant: [0.07, 0.07]    # k1 = k2 [Nm/A]
  friction:                       # eq. 3, both joints
    a1: 1.5
    a2: 2.0
    a3: 40
    a4: 1.0
    a5: 0.05
  current_limit: [4.0, 4.0]       # |I_i| <= 4 A
  velocity_limit: [2.618, 2.618]  # 25 rpm [rad/s]
  acceleration_limit: [4.0, 4.0]  # [rad/s^2]
  position_limits_deg:
    alpha: [-170, 170]
    beta: [-160, 160]
  encoder:
    velocity_resolution: 0.04     # [rad/s]
    position_resolution: 9.587379924285257e-05  # 2 pi / 2^16 [rad]
  elbow: up

# The simulated plant's "true" parameters differ from the model above on purpose.
plant:
  payload: 0.5                 # point mass at the tool [kg]
  friction_scale: 1.3          # true friction = 1.3 x model friction
  motor_constant_scale: 0.95   # true k = 0.95 x model k
  joint_offsets_deg: [0, 0]    # true angle = encoder reading + offset
  io_delay: 0.0                # [s]
  max_substep: 0.001           # RK4 step bound [s]
  quantize: true               # encoder quantisation (position 2 pi/2^16, velocity 0.04 rad/s)

# Where drawings land: world = origin + scale * (x, -y) for SVG root user units (README).
# Without `scale`, the SVG's own width/height/viewBox decide (user units in mm -> 0.001).
drawing:
  origin: [0.0, 0.0]

planning:
  tolerance: 0.001      # max deviation of the executed tool path from the drawing [m]
  min_sin_beta: 0.05    # drawn paths closer to a singularity (|sin beta| < 0.05) are rejected

# The controller (armop's tuned defaults; `armop simulate --paper` gives the paper's settings).
# Tuned for robustness with `armop sweep` over the plant-mismatch box of issue 8 (payload
# 0..1.5 kg, friction x0.6..1.6, motor constant x0.85..1.1, joint offsets +-0.2 deg, I/O delay
# 0..5 ms): max error <= 5 mm on scenarios 1 and 2 for every plant of the sample (README).
control:
  dt: 0.02                       # controller period [s]
  controller: mpc                # mpc | pid | ff
  horizon: 5                     # N
  Q: [100000, 100000, 3000, 3000]  # diag, on [alpha, beta, alpha_dot, beta_dot] (paper: 100, 100, 0.1, 0.1)
  R: [2.5, 2.5]                  # diag, on input increments
  terminal_cost: riccati         # stage N weighs the LQR cost-to-go: N = 5 acts like an infinite horizon
  disturbance_rejection: feedforward  # u_ref = u_ff - d_hat: a heavier tool is compensated at once
  model_friction_scale: 0.3      # the MPC counts on 0.3 x the model's friction; d absorbs the rest
  estimator:
    initial_disturbance: 10      # [A] std of d at the start: the first samples identify a payload
    velocity_noise: 0.06         # [rad/s] the 0.04 rad/s velocity steps read 0 below 0.02 rad/s (a
                                 # bias in the slow final approach, not white noise): trust them
                                 # less than their step, the 2^16 position encoder more
  prediction: time_varying       # frozen (the paper) | time_varying
  input_limit: [4.0, 4.0]        # [A]
  state_constraints: true        # joint position and velocity boxes (eq. 26)
  state_estimate: kalman         # encoder | kalman
  offset_free: true              # input-disturbance estimate in the prediction
  friction_linearization: dissipative
  pid:                           # the baseline: u = u_ff + kp e + ki int(e) + kd de/dt
    kp: [25.0, 8.0]              # [A/rad]
    ki: [60.0, 20.0]             # [A/(rad s)]
    kd: [3.0, 0.8]               # [A s/rad]
    anti_windup: true

# armop serve: between runs the arm holds its pose (hold: PID about the pose with gravity
# feed-forward) or rests on its brakes (brake). After a stop or a fault it is always braked.
server:
  idle: hold

# The camera looking at the arm's plane (paper Section 2.2; vision/camera_setup.hpp). Without
# `calibration:` it is the synthetic default: 1936x1216, 8 mm lens, 2 m in front of the arm, mild
# barrel distortion. A real camera: `armop calibrate ... --out camera.yaml`, then
# `calibration: camera.yaml` (relative to this file), whose plane homography `armop template
# --snapshot` uses. Alternatively `plane_homography: [9 numbers]` (row-major, image pixel
# (u, v, 1) -> world metres (x, y, 1) in the arm's plane, OpenCV pixels) without a calibration.
camera:
  source: synthetic          # synthetic | v4l2:DEV | aravis:NAME | file:GLOB | gst:PIPELINE
  on_lost: hold              # a lost or ambiguous marker: hold | encoders | stop
  max_blind: 0.25            # hold: longest run on the prediction of the last frame [s], then a safe stop
  markers:                   # orange circles, 4 cm (paper Section 5.1)
    diameter: 0.04           # [m]
    plane_offset: 0.06       # marker plane in front of the joint plane [m]
    offsets:                 # marker - joint centre, (along, across) the carrying link [m]
      shoulder: [0.0, 0.0]
      elbow: [0.0, 0.0]
      tool: [0.0, 0.0]
  synthetic:                 # the simulated camera's imperfections
    noise_std: 2.0           # sensor noise [grey levels]
    exposure: 0.002          # [s]
    exposure_jitter: 0.1     # relative brightness std
    latency: 0.005           # middle of exposure to frame available [s]
    frame_rate: 166          # [1/s] (IDS UI-3060CP)
    motion_blur: true
    seed: 1
