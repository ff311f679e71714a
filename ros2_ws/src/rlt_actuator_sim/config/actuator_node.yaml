# Parameters of actuator_node. The paper's actuator and viscous damper, simulated.
# Units are SI; each value is the default declared by the node.
actuator_node:
  ros__parameters:
    hardware: simulated                         # Hardware backend playing the setpoints. (simulated)
    sample_period: 0.001                        # Setpoint sample period (1 kHz). [s] (> 0.0, <= 1.0)
    natural_frequency: 100.0                    # Actuator natural circular frequency wn of G(s). [rad/s] (> 0.0, <= 100000.0)
    damping_ratio: 0.8                          # Actuator damping ratio zeta of G(s). (> 0.0, <= 100.0)
    damper_coefficient: 4000.0                  # Damper coefficient c in R = c sgn(v)|v|^alpha. [N*(s/m)^alpha] (>= 0.0, <= 1000000000.0)
    damper_exponent: 0.5                        # Damper velocity exponent alpha. (> 0.0, <= 10.0)
    stroke_limit: 0.25                          # Largest |command| the actuator accepts. [m] (> 0.0, <= 10.0)
    displacement_noise: 0.0                     # Standard deviation of displacement measurement noise. [m] (>= 0.0, <= 1.0)
    force_noise: 0.0                            # Standard deviation of force measurement noise. [N] (>= 0.0, <= 1000000000.0)
    noise_seed: 0                               # Seed of the measurement-noise generator. (>= 0, <= 2147483647)
    clock: accelerated                          # Test clock of the run; selects the stream QoS (real time needs a deeper history). (accelerated | realtime)
    buffer_depth: 1.0                           # Real time: look-ahead buffer of setpoints played on the actuator side's own clock; sized for host stalls of up to 0.56 s plus the stream's lead (restart_node.stream_lead must not exceed it). [s] (> 0.0, <= 4.0)
    start_depth: 0.5                            # Real time: the playback clock starts once the buffer holds this much, or this long after the first block, whichever comes first (a margin from the first tick on). [s] (>= 0.0, <= 4.0)
    starvation_limit: 1.0                       # Real time: consecutive time the buffer may stay empty (the last command held) before the actuator aborts on its own and returns to the initial state. [s] (> 0.0, <= 60.0)
    abort_ramp_duration: 1.0                    # Length of the quadratic return to the initial state when the actuator aborts on its own (peak velocity 2 |d - d_0| / duration). [s] (> 0.0, <= 60.0)
    loop_spin: 0.0                              # Real time: busy-wait before each tick of the playback clock, for precision at the cost of CPU (0: sleep only). [s] (>= 0.0, <= 0.001)
    diagnostics_period: 1.0                     # Period of the playback timing published on /diagnostics. [s] (>= 0.05, <= 60.0)
    exit_on_finish: true                        # Exit once the end of the test has been played.
