# A published OpenSees model as it is written: OpenSees' Example 3.1/3.3 reinforced-concrete portal frame
# (models/rc_portal_frame_kip_in.py: forceBeamColumn columns of Concrete01/Steel01 fibres, PDelta, its gravity
# analysis in build, masses P/g), in its own units (kip, inch, second: model_units kip-in-s; the target and the
# force are converted at the boundary). The backend takes the state after gravity as the initial state. The
# paper's damper acts between the top-left node and the ground; AlphaOS (alpha -0.05).
name: rc-frame-kip-in
description: >-
  OpenSees Example 3.1/3.3 RC portal frame (fibre columns, PDelta, gravity first) in kip-in-s, AlphaOS alpha
  -0.05, the paper's damper at the top-left node; El Centro N-S at 2 m/s^2, 37 s.
clock: accelerated
methods: [rlt, rtht]
reference_velocity: implicit    # (sdof only) other models: the integrator's own velocity at each target

nodes:
  numerical_node:
    ros__parameters:
      model: opensees
      model_file: package://rlt_numerical/models/rc_portal_frame_kip_in.py
      model_units: kip-in-s     # the model file's units (converted at the boundary; everything else is SI)
      integrator: alpha_os      # OpenSees AlphaOS; central_difference is refused (massless rotations)
      alpha: -0.05              # - (HHT alpha; OpenSees alpha = 1 + alpha)
      target_pga: 2.0           # m/s^2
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
