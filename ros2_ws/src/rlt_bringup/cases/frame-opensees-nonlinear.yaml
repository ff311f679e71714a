# A nonlinear refined model: a 3-story steel moment frame in OpenSees (models/steel_frame_3story.py:
# displacement-based beam-columns with fibre wide-flange sections of Steel02, 2 % Rayleigh damping), the
# experimental damper in the first story, El Centro N-S scaled to 3 m/s^2 so that the first-story column
# bases yield (1.6 x the yield strain); OpenSees' AlphaOS integrator (alpha -0.05). The restart loading is as
# in paper-simulation; the damper moves at up to 0.40 m/s, so the actuator's acceleration limit is raised:
# the quadratic reset starts with its own velocity (-2 d / T_reset), not the load's end velocity: a velocity
# step of up to about 0.4 m/s over one 1-ms sample at the end of each load stage.
name: frame-opensees-nonlinear
description: >-
  OpenSees 3-story steel moment frame with fibre sections (Steel02, fy 345 MPa), AlphaOS alpha -0.05,
  the paper's damper in the first story; El Centro N-S at 3 m/s^2 (yielding), 37 s.
clock: accelerated
methods: [rlt, rtht]
reference_velocity: implicit    # (sdof only) other models: the integrator's own velocity at each target

nodes:
  numerical_node:
    ros__parameters:
      model: opensees
      model_file: package://rlt_numerical/models/steel_frame_3story.py
      integrator: alpha_os      # OpenSees AlphaOS (initial-stiffness operator splitting)
      alpha: -0.05              # - (HHT alpha; OpenSees alpha = 0.95)
      target_pga: 3.0           # m/s^2: the first-story columns yield
      dt: 0.01                  # s
      ground_motion_file: package://rlt_numerical/ground_motions/RSN6_IMPVALL.I_I-ELC180.AT2
      ground_motion_units: auto # from the AT2 header (g)
      duration: 37.0            # s -> 3700 steps
      compute_delay: 0.023      # s per step, longer than dt: restarts are needed
  restart_node:
    ros__parameters:
      sample_period: 0.001      # s (1 kHz)
      dt: 0.01                  # s, must equal numerical_node.dt
      initial_displacement: 0.0 # m
      reset_duration: 1.0       # s, quadratic return to the initial state
      reset_profile: quadratic
      cycle_period: 38.0        # s, fixed restart period (37 s load + 1 s reset for the last cycle)
      settle_time: 0.0          # s
      repeat_tolerance: 0.02    # -, normalised RMS force difference vs the previous cycle
      force_floor: 1.0          # N
      max_attempts: 3
      exhausted_policy: abort
      stroke_limit: 0.25        # m
      block_size: 4096          # samples per block (accelerated)
      stream_window: 16         # blocks in flight
  actuator_node:
    ros__parameters:
      hardware: simulated
      sample_period: 0.001      # s
      natural_frequency: 100.0  # rad/s
      damping_ratio: 0.8        # -
      damper_coefficient: 4000.0  # N*(s/m)^0.5
      damper_exponent: 0.5      # -
      stroke_limit: 0.25        # m
      acceleration_limit: 1000.0  # m/s^2 (default 500): the reset's velocity step at up to 0.4 m/s
      displacement_noise: 0.0   # m
      force_noise: 0.0          # N

method_overrides:
  # The paper's conventional RTHT is the ideal real-time test of the same loop (its Table 1 compares
  # RTHT-RLT against it): targets arrive within the step, so it runs without the emulated delay.
  rtht:
    numerical_node:
      compute_delay: 0.0        # s
