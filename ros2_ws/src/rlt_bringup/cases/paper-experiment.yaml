# The paper's experimental case (Xu et al., Section 4, Table 2), in real time with the simulated actuator and
# damper: the frame of the experiments, El Centro 1940 N-S at 30 gal for 6 s (600 steps of 0.01 s), and three
# runs: RTHT-RLT-1 (restart period 7 s: 600 x 7 = 4200 s), RTHT-RLT-2 (8 s: 4800 s) and the conventional RTHT
# (6 s). Units are SI throughout.
#
# Frame (Section 4.1): M = 36000 kg, K = 1.42 kN/mm = 1.42e6 N/m. The paper prints the damping as
# "9050 kN*s/mm", which would be 9.05e9 N*s/m, twenty thousand times critical; we read it as 9050 N*s/m,
# a damping ratio of 9050 / (2 sqrt(K M)) = 2.0 % (first period 2 pi sqrt(M/K) = 1.00 s).
# The specimen and the loading system are the paper's models (Section 3): the damper R = 4000 sgn(v)|v|^0.5 and
# G(s) = 100^2/(s^2 + 2 0.8 100 s + 100^2) at 1 kHz; the experiments' real damper and actuator are not given.
name: paper-experiment
description: >-
  Paper's experimental case in real time: frame M 36000 kg, K 1.42e6 N/m, C 9050 N s/m (2 %), simulated damper
  R = 4000 sgn(v)|v|^0.5 and actuator at 1 kHz; El Centro N-S at 30 gal, 6 s; RTHT-RLT with 7-s and 8-s restart
  periods (4200 s and 4800 s) and the conventional RTHT.
clock: realtime                 # the case is about the real-time stream; --clock accelerated runs it unpaced
reference_velocity: implicit    # damper on the central-difference velocity, solved per step

nodes:
  numerical_node:
    ros__parameters:
      mass: 36000.0             # kg
      damping: 9050.0           # N*s/m (2.0 % of critical; see the header)
      stiffness: 1420000.0      # N/m
      dt: 0.01                  # s, central difference step
      ground_motion_file: package://rlt_numerical/ground_motions/RSN6_IMPVALL.I_I-ELC180.AT2
      ground_motion_units: auto # from the AT2 header (g)
      target_pga: 0.30          # m/s^2 (30 gal)
      duration: 6.0             # s -> 600 steps
      compute_delay: 0.023      # s per step of wall time (the emulated refined model), overlapped with the reset
  restart_node:
    ros__parameters:
      sample_period: 0.001      # s (1 kHz)
      dt: 0.01                  # s, must equal numerical_node.dt
      initial_displacement: 0.0 # m
      reset_duration: 1.0       # s, quadratic return to the initial state
      reset_profile: quadratic
      cycle_period: 7.0         # s, per run below
      settle_time: 0.0          # s
      repeat_tolerance: 0.02    # -, normalised RMS force difference vs the previous cycle
      force_floor: 1.0          # N
      max_attempts: 3
      exhausted_policy: abort
      stroke_limit: 0.25        # m
      stream_period: 0.01       # s, one block of 10 samples per tick
      stream_lead: 0.75         # s in flight: rides out host stalls up to ~0.7 s; with the 23-ms computation
                                # it still fits in the 1-s reset, so every cycle keeps its fixed period
      hold_lead: 0.75           # s
  actuator_node:
    ros__parameters:
      hardware: simulated
      sample_period: 0.001      # s
      natural_frequency: 100.0  # rad/s
      damping_ratio: 0.8        # -
      damper_coefficient: 4000.0  # N*(s/m)^0.5
      damper_exponent: 0.5      # -
      stroke_limit: 0.25        # m
      buffer_depth: 1.0         # s, look-ahead buffer (>= stream_lead + stream_period)
      starvation_limit: 1.0     # s of empty buffer before the actuator aborts by itself
      abort_velocity: 0.05      # m/s, speed bound of the return to rest after an abort
      abort_acceleration: 10.0  # m/s^2, its acceleration bound (about 1 g)

method_overrides:
  rtht:
    numerical_node:
      compute_delay: 0.0        # s: the ideal real-time test of the same loop, as in paper-simulation
    restart_node:
      # The conventional test cannot stream ahead: each ramp is known only when its target arrives, and
      # while waiting the stream commits to holding for hold_lead, a pause at every step. 10 ms keeps the
      # pause near one step; a host stall longer than it starves the playback (counted as underruns).
      hold_lead: 0.01           # s

runs:
  rlt-1: {method: rlt, overrides: {restart_node: {cycle_period: 7.0}}}   # RTHT-RLT-1, 4200 s
  rlt-2: {method: rlt, overrides: {restart_node: {cycle_period: 8.0}}}   # RTHT-RLT-2, 4800 s
  rtht: {method: rtht}                                                   # conventional RTHT, 6 s
  # RTHT-RLT from a 0.5-s window after a 0.5-s run-up, checked every 100th windowed cycle, a smooth 0.5-s
  # reset and 0.2 s at rest, no fixed period: `rlt plan paper-experiment --method rlt-window`.
  rlt-window:
    method: rlt
    overrides:
      restart_node: {restart_window: 0.5, runup_duration: 0.5, window_check_every: 100, cycle_period: 0.0,
                     settle_time: 0.2, reset_profile: smooth, reset_duration: 0.5}
  # rlt-best, the recommended configuration (docs/compensation.md), in real time: rlt-window's restarts with the
  # ilc compensator, whose model starts 20 % off (80 rad/s, 0.96) and is identified from the test's own loads.
  rlt-best:
    method: rlt
    overrides:
      restart_node: {restart_window: 0.5, runup_duration: 0.5, window_check_every: 100, cycle_period: 0.0,
                     settle_time: 0.2, reset_profile: smooth, reset_duration: 0.5, compensation: ilc,
                     compensator_natural_frequency: 80.0, compensator_damping_ratio: 0.96, identify_every: 10}
