# Parameters of actuator_node. The paper's actuator and viscous damper, simulated.
# Units are SI; each value is the default declared by the node.
actuator_node:
  ros__parameters:
    hardware: simulated                         # Hardware backend playing the setpoints: the simulated actuator and damper, or a UDP bridge to an external real-time controller (or rlt emulator). (simulated | udp)
    controller_host: "127.0.0.1"                # udp: address of the controller.
    controller_port: 47000                      # udp: UDP port of the controller. (>= 1, <= 65535)
    bridge_mode: stream                         # udp: stream (each setpoint played on arrival; in real time one per tick of this node) or upload (each block sent as a numbered trajectory, acknowledged, then played on the controller's clock; in real time the controller's queue is the look-ahead buffer). (stream | upload)
    bridge_timeout: 0.02                        # udp: wait for an answer before resending. [s] (> 0.0, <= 10.0)
    bridge_retries: 50                          # udp: resends of one request before the controller counts as lost. (>= 0, <= 100000)
    controller_heartbeat_period: 0.1            # udp: heartbeat to the controller when nothing else is sent. [s] (>= 0.001, <= 10.0)
    controller_heartbeat_timeout: 1.0           # udp: the controller's silence that aborts the test (the controller returns to rest on its own after the same silence of the bridge). [s] (> 0.0, <= 60.0)
    max_datagram: 1472                          # udp: largest datagram sent (1472: one Ethernet frame; loopback allows 65507). [B] (>= 64, <= 65507)
    controller_key_file: ""                     # udp: the lab key (rlt keygen, mode 0600): protocol version 2, every datagram authenticated. Empty: version 1, unauthenticated, to a controller on loopback only.
    controller_allow_v1: false                  # udp: allow version 1 (unauthenticated) to a controller that is not on loopback.
    controller_refusal_limit: 0.5               # udp: share of the datagrams received over a second (at least 20 refused) that may be refused before the test aborts. (> 0.0, <= 1.0)
    controller_timing_check: true               # udp: check the controller's feedback timing from the data during the test (docs/controller_protocol.md section 3.3).
    initial_position: 0.0                       # udp: the case's initial displacement d_0 (rlt run sets it from restart_node.initial_displacement): the controller must rest there, within 0.1 mm, to arm. [m] (>= -10.0, <= 10.0)
    sample_period: 0.001                        # Setpoint sample period (1 kHz). [s] (> 0.0, <= 1.0)
    natural_frequency: 100.0                    # Actuator natural circular frequency wn of G(s). [rad/s] (> 0.0, <= 100000.0)
    damping_ratio: 0.8                          # Actuator damping ratio zeta of G(s). (> 0.0, <= 100.0)
    damper_coefficient: 4000.0                  # Damper coefficient c in R = c sgn(v)|v|^alpha. [N*(s/m)^alpha] (>= 0.0, <= 1000000000.0)
    damper_exponent: 0.5                        # Damper velocity exponent alpha. (> 0.0, <= 10.0)
    specimen: viscous                           # Simulated specimen: viscous (the paper's damper), maxwell (that dashpot in series with a spring, relaxation time relaxation_time) or bouc_wen (hysteretic, bouc_wen_*). (viscous | maxwell | bouc_wen)
    relaxation_time: 0.3                        # Maxwell damper: c / k_d, which sets the spring k_d. [s] (> 0.0, <= 1000.0)
    bouc_wen_stiffness: 200000.0                # Bouc-Wen: initial stiffness k. [N/m] (> 0.0, <= 1000000000000.0)
    bouc_wen_post_yield_ratio: 0.1              # Bouc-Wen: post-yield stiffness ratio a. (>= 0.0, <= 0.999)
    bouc_wen_A: 1.0                             # Bouc-Wen: A. (> 0.0, <= 1000000.0)
    bouc_wen_beta: 150.0                        # Bouc-Wen: beta. [1/m] (>= -1000000000.0, <= 1000000000.0)
    bouc_wen_gamma: 50.0                        # Bouc-Wen: gamma (beta + gamma > 0). [1/m] (>= -1000000000.0, <= 1000000000.0)
    bouc_wen_n: 1.0                             # Bouc-Wen: smoothness n. (>= 1.0, <= 20.0)
    stroke_limit: 0.25                          # Largest |command| the actuator accepts. [m] (> 0.0, <= 10.0)
    displacement_noise: 0.0                     # Standard deviation of displacement measurement noise. [m] (>= 0.0, <= 1.0)
    force_noise: 0.0                            # Standard deviation of force measurement noise. [N] (>= 0.0, <= 1000000000.0)
    noise_seed: 0                               # Seed of the measurement-noise generator. (>= 0, <= 2147483647)
    clock: accelerated                          # Test clock of the run; selects the stream QoS (real time needs a deeper history). (accelerated | realtime)
    buffer_depth: 1.0                           # Real time: look-ahead buffer of setpoints played on the actuator side's own clock; sized for host stalls of up to 0.56 s plus the stream's lead (restart_node.stream_lead must not exceed it). [s] (> 0.0, <= 4.0)
    start_depth: 0.5                            # Real time: the playback clock starts once the buffer holds this much, or this long after the first block, whichever comes first (a margin from the first tick on). [s] (>= 0.0, <= 4.0)
    starvation_limit: 1.0                       # Real time: consecutive time the buffer may stay empty (the last command held) before the actuator aborts on its own and returns to the initial state. [s] (> 0.0, <= 60.0)
    velocity_limit: 0.5                         # Largest |command velocity| (backward difference at the sample period); the paper cases reach 0.09 m/s. [m/s] (> 0.0, <= 100.0)
    acceleration_limit: 500.0                   # Largest |command acceleration| (second difference at the sample period); the corners of a restart cycle (load end to reset) reach about 110 m/s^2 at 1 kHz in the paper cases. [m/s^2] (> 0.0, <= 10000000.0)
    jump_limit: 0.002                           # Largest |change| between consecutive setpoints, whatever the time between them. [m] (> 0.0, <= 10.0)
    force_limit: 50000.0                        # Largest |measured force|. [N] (> 0.0, <= 1000000000.0)
    abort_velocity: 0.05                        # Speed bound of the return to the initial state on an abort (it first brakes the motion under way, then travels back). [m/s] (> 0.0, <= 10.0)
    abort_acceleration: 10.0                    # Acceleration bound of that return (about 1 g: the motion under way stops within v^2 / 2a). [m/s^2] (> 0.0, <= 10000.0)
    heartbeat_period: 0.1                       # Period of this node's heartbeat on rlt/heartbeat. [s] (>= 0.01, <= 10.0)
    heartbeat_timeout: 2.0                      # Silence of the restart node (after its first heartbeat) that aborts the test. [s] (>= 0.05, <= 3600.0)
    loop_spin: 0.0                              # Real time: busy-wait before each tick of the playback clock, for precision at the cost of CPU (0: sleep only). [s] (>= 0.0, <= 0.001)
    diagnostics_period: 1.0                     # Period of the playback timing published on /diagnostics. [s] (>= 0.05, <= 60.0)
    exit_on_finish: true                        # Exit once the end of the test has been played.
    session: 0                                  # The run's session id (rlt run draws a random one): every rlt_msgs message this node publishes carries it, and messages of another session (another run in the same ROS domain, or stale samples of an earlier one) are dropped and counted. 0: a graph started by hand. (>= 0, <= 9223372036854775807)
    recorded: false                             # The run is recorded by recorder_node: the restart node watches its heartbeat (a dead or hung recorder stops the test), and every node waits for it to subscribe to its topics before it ends.
    key_file: ""                                # The run key (rlt keygen; mode 0600): this node tags every setpoint block, measurement block, target and force it publishes (HMAC-SHA256) and refuses, counted, every one it receives that is unauthenticated or replayed (docs/multi_host.md). Empty: none is tagged or checked (a graph started by hand, warned at start).
