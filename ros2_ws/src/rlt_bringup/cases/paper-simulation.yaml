# The paper's numerical-simulation case (Xu et al., Section 3; numbers in shared/reference/method.md):
# SDOF frame + nonlinear viscous damper on a simulated servo-hydraulic actuator, El Centro 1940 N-S
# scaled to 30 gal, 37 s (3700 steps of 0.01 s), emulated computational delay 0.023 s per step,
# restart period 38 s, reset 1 s (quadratic). Units are SI throughout.
name: paper-simulation
description: >-
  Paper's simulation case: SDOF frame (M 1.62e6 kg, C 2.879e5 N s/m, K 3.2e7 N/m) with a viscous damper
  R = 4000 sgn(v)|v|^0.5 loaded by G(s) = 100^2/(s^2 + 2 0.8 100 s + 100^2) at 1 kHz; El Centro N-S at 30 gal, 37 s.
clock: accelerated              # 3700 cycles of 38 s would take 39 h in real time
methods: [rlt, rtht]
reference_velocity: implicit    # damper on the central-difference velocity, solved per step

nodes:
  numerical_node:
    ros__parameters:
      mass: 1620000.0         # kg
      damping: 287900.0         # N*s/m
      stiffness: 32000000.0     # N/m
      dt: 0.01                  # s, central difference step
      ground_motion_file: package://rlt_numerical/ground_motions/RSN6_IMPVALL.I_I-ELC180.AT2
      ground_motion_units: auto # from the AT2 header (g)
      target_pga: 0.30          # m/s^2 (30 gal)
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

# Named runs: `rlt run paper-simulation` runs all four. rlt-window restarts from a 0.5-s window after a 0.5-s
# run-up (docs/restart-window.md has the convergence study behind the choice), checks the window every 100th
# windowed cycle against 1 s, resets smoothly in 0.5 s (no velocity step at the end of the load), has no fixed
# period and waits 0.2 s at rest after each reset: 1.76 h of test time instead of 39 h, with the full
# restarts' forces (`rlt plan paper-simulation`).
runs:
  rlt: {method: rlt}
  rtht: {method: rtht}
  rlt-window:
    method: rlt
    overrides:
      restart_node: {restart_window: 0.5, runup_duration: 0.5, window_check_every: 100, cycle_period: 0.0,
                     settle_time: 0.2, reset_profile: smooth, reset_duration: 0.5}
  # rlt-best, the recommended configuration (docs/compensation.md): rlt-window's restarts, and the inverse of the
  # actuator's model with learning across restarts (ilc); the model is identified from the test's own loads,
  # the first and every 10th (it starts 20 % off on purpose: 80 rad/s and 0.96 instead of 100 and 0.8).
  rlt-best:
    method: rlt
    overrides:
      restart_node: {restart_window: 0.5, runup_duration: 0.5, window_check_every: 100, cycle_period: 0.0,
                     settle_time: 0.2, reset_profile: smooth, reset_duration: 0.5, compensation: ilc,
                     compensator_natural_frequency: 80.0, compensator_damping_ratio: 0.96, identify_every: 10}
