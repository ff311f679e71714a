# The paper's frame as an OpenSees finite-element model (models/paper_frame_2d.py): a 2-D portal frame of
# elastic beam-columns whose first mode has the paper's M, K and C, coupled to the experimental damper
# through OpenSees' AlphaOS integrator (alpha 0: no numerical damping). Its response equals the SDOF
# paper-simulation case's up to the integrator (alpha-OS instead of central difference).
name: frame-opensees
description: >-
  OpenSees 2-D portal frame (elastic beam-columns, first mode M 1.62e6 kg, K 3.2e7 N/m, C 2.879e5 N s/m),
  AlphaOS, the paper's damper between the top-left node and the ground; El Centro N-S at 30 gal, 37 s.
clock: accelerated
methods: [rlt, rtht]
reference_velocity: implicit    # (sdof only) other models: the integrator's own velocity at each target

nodes:
  numerical_node:
    ros__parameters:
      model: opensees
      model_file: package://rlt_numerical/models/paper_frame_2d.py
      integrator: alpha_os      # OpenSees AlphaOS; central_difference is refused (massless rotations)
      alpha: 0.0                # - (HHT alpha; OpenSees alpha = 1 + alpha)
      target_pga: 0.30          # m/s^2 (30 gal)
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
      displacement_noise: 0.0   # m
      force_noise: 0.0          # N

method_overrides:
  # The paper's conventional RTHT is the ideal real-time test of the same loop (its Table 1 compares
  # RTHT-RLT against it): targets arrive within the step, so it runs without the emulated delay.
  rtht:
    numerical_node:
      compute_delay: 0.0        # s
