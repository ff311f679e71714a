# A specimen restart loading does not suit (the paper says so): a Bouc-Wen hysteretic element (k 2e5 N/m,
# post-yield ratio 0.1, yield displacement A / (beta + gamma) = 5 mm) on the paper's SDOF frame and actuator,
# 4 s of El Centro N-S scaled to 300 gal so that it yields. A restart returns the displacement to d_0 but not
# the element's hysteretic state, so the next cycle's force differs over the shared history: the judgment must
# see it. `rlt` aborts when the attempts are exhausted (the default); `rlt-flag` accepts the last attempt,
# flagged. Neither accepts a force silently. No pure-numerical reference: compared run against run.
name: hysteretic-specimen
description: >-
  Paper's SDOF frame with a Bouc-Wen hysteretic specimen (k 2e5 N/m, yield 5 mm) on the paper's actuator; El
  Centro N-S at 300 gal, 4 s; the repeatability check flags or aborts.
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
      target_pga: 3.0           # m/s^2 (300 gal)
      duration: 4.0             # s -> 400 steps
      compute_delay: 0.023      # s per step
  restart_node:
    ros__parameters:
      sample_period: 0.001      # s
      dt: 0.01                  # s
      reset_duration: 0.5       # s
      reset_profile: smooth
      cycle_period: 0.0         # s
      settle_time: 0.2          # s
      repeat_tolerance: 0.02
      max_attempts: 3
  actuator_node:
    ros__parameters:
      sample_period: 0.001      # s
      natural_frequency: 100.0  # rad/s
      damping_ratio: 0.8
      specimen: bouc_wen
      bouc_wen_stiffness: 200000.0  # N/m
      bouc_wen_post_yield_ratio: 0.1
      bouc_wen_A: 1.0
      bouc_wen_beta: 150.0      # 1/m
      bouc_wen_gamma: 50.0      # 1/m
      bouc_wen_n: 1.0

runs:
  rlt: {method: rlt}
  rlt-flag:
    method: rlt
    overrides:
      restart_node: {exhausted_policy: accept}
