# A specimen with a memory, for the restart window and its check: the paper's SDOF frame and actuator with a
# Maxwell viscoelastic damper (a linear dashpot c = 20 kN s/m in series with a spring k_d = c / tau, relaxation
# time tau = 0.3 s), 8 s of El Centro N-S at 30 gal. Its force remembers about 5 tau = 1.5 s of the motion, so a
# 0.2-s window is too short: the window check (and the repeatability check of the windowed loads) must widen it
# until the forces agree with the full restarts'. 2 s at rest after each reset let the spring relax (7 tau).
# The pure-numerical reference models a viscous damper only: this case is compared run against run.
name: viscoelastic-damper
description: >-
  Paper's SDOF frame with a Maxwell damper (c 20 kN s/m, relaxation time 0.3 s) on the paper's actuator; El Centro
  N-S at 30 gal, 8 s; full restarts against a 0.2-s restart window that its check widens.
clock: accelerated
methods: [rlt]
reference_velocity: implicit

nodes:
  numerical_node:
    ros__parameters:
      mass: 1620000.0           # kg
      damping: 287900.0         # N*s/m
      stiffness: 32000000.0     # N/m
      dt: 0.01                  # s
      ground_motion_file: package://rlt_numerical/ground_motions/RSN6_IMPVALL.I_I-ELC180.AT2
      ground_motion_units: auto
      target_pga: 0.30          # m/s^2
      duration: 8.0             # s -> 800 steps
      compute_delay: 0.023      # s per step
  restart_node:
    ros__parameters:
      sample_period: 0.001      # s
      dt: 0.01                  # s
      reset_duration: 0.5       # s
      reset_profile: smooth
      cycle_period: 0.0         # s: no fixed period
      settle_time: 2.0          # s at rest after each reset: the spring relaxes
      repeat_tolerance: 0.02
      force_floor: 1.0          # N
      max_attempts: 3
      exhausted_policy: abort
  actuator_node:
    ros__parameters:
      sample_period: 0.001      # s
      natural_frequency: 100.0  # rad/s
      damping_ratio: 0.8
      specimen: maxwell
      damper_coefficient: 20000.0  # N*s/m (exponent 1: a linear dashpot)
      damper_exponent: 1.0
      relaxation_time: 0.3      # s

runs:
  rlt: {method: rlt}
  rlt-window:
    method: rlt
    overrides:
      restart_node: {restart_window: 0.2, runup_duration: 0.5, window_check_every: 50}
