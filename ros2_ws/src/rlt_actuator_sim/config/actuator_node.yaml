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
    exit_on_finish: true                        # Exit once the end of the test has been played.
