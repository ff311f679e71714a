# A refined linear model of the paper's frame: a uniform 5-story shear building whose first mode has the
# paper's frequency (omega_1 = sqrt(K/M) = 4.444 rad/s) and whose floors together weigh the paper's M,
# Rayleigh damping 2 % at modes 1 and 2, integrated with the CR algorithm (Chen & Ricles 2008). The
# experimental damper (the paper's, on the simulated actuator) acts in the first story. El Centro N-S at
# 30 gal, 37 s, emulated delay 0.023 s per step; everything else as in paper-simulation.
name: frame-mdof
description: >-
  5-story shear building (324 t and 7.90e7 N/m per story; modes 4.44, 12.97, 20.45, 26.27, 29.96 rad/s),
  CR integrator, the paper's damper in the first story; El Centro N-S at 30 gal, 37 s.
clock: accelerated
methods: [rlt, rtht]
reference_velocity: implicit    # (sdof only) other models: the integrator's own velocity at each target

nodes:
  numerical_node:
    ros__parameters:
      model: shear_building
      integrator: cr            # unconditionally stable explicit (central_difference also stable here)
      stories: 5
      story_mass: 324000.0      # kg per floor (5 x 324 t = the paper's M)
      story_stiffness: 78998640.12593317  # N/m per story: omega_1 = 2 sqrt(k/m) sin(pi/22) = 4.444 rad/s
      damping_ratio: 0.02       # - at modes 1 and 2
      rayleigh_mode_1: 1
      rayleigh_mode_2: 2
      damper_dof: 1             # first floor ...
      damper_reference_dof: 0   # ... to the ground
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
