# Parameters of restart_node. Restart loading with the paper's 38-s period.
# Units are SI; each value is the default declared by the node.
restart_node:
  ros__parameters:
    method: rlt                                 # Loading method: rlt (restart loading) or rtht (conventional, no restarts). (rlt | rtht)
    clock: accelerated                          # Test clock: accelerated (unpaced, flow-controlled) or realtime (1 kHz wall clock). (accelerated | realtime)
    sample_period: 0.001                        # Setpoint sample period (1 kHz). [s] (> 0.0, <= 1.0)
    dt: 0.01                                    # Integration step of the numerical substructure; a whole multiple of sample_period. [s] (> 0.0, <= 10.0)
    initial_displacement: 0.0                   # Initial state d_0 the specimen starts, resets and ends at. [m] (>= -10.0, <= 10.0)
    reset_duration: 1.0                         # Duration of the static reset to the initial state. [s] (> 0.0, <= 3600.0)
    reset_profile: quadratic                    # Shape of the reset in time. (quadratic)
    cycle_period: 38.0                          # Fixed restart period (load + reset + wait); 0 for none. [s] (>= 0.0, <= 1000000.0)
    settle_time: 0.0                            # Least wait at the initial state after each reset. [s] (>= 0.0, <= 3600.0)
    repeat_tolerance: 0.02                      # Largest normalised RMS force difference from the previous cycle over the common history for a cycle to be accepted. (>= 0.0, <= 1000.0)
    force_floor: 1.0                            # Floor of the RMS force used to normalise the repeatability error. [N] (> 0.0, <= 1000000000.0)
    max_attempts: 3                             # Loadings allowed per cycle before the exhausted policy applies. (>= 1, <= 1000)
    exhausted_policy: abort                     # When attempts are exhausted: abort the test or accept the last attempt with a flag. (abort | accept)
    stroke_limit: 0.25                          # Largest |target| accepted; a target beyond it aborts the test. [m] (> 0.0, <= 10.0)
    abort_velocity: 0.05                        # Speed bound of the return to the initial state when the test aborts (it first brakes the motion under way, then travels back). [m/s] (> 0.0, <= 10.0)
    abort_acceleration: 10.0                    # Acceleration bound of that return (about 1 g: the motion under way stops within v^2 / 2a). [m/s^2] (> 0.0, <= 10000.0)
    heartbeat_period: 0.1                       # Period of this node's heartbeat on rlt/heartbeat. [s] (>= 0.01, <= 10.0)
    heartbeat_timeout: 2.0                      # Silence of the numerical or actuator node (after its first heartbeat) that aborts the test. [s] (>= 0.05, <= 3600.0)
    block_size: 4096                            # Samples per setpoint block in accelerated mode (real time sends 1). (>= 1, <= 1000000)
    stream_window: 16                           # Setpoint blocks in flight before waiting for their measurements. (>= 1, <= 128)
    record_window: 0                            # Accelerated mode: setpoint or measurement blocks the stream may run ahead of what the recorder reports written (rlt/record_progress); 0: do not wait for a recorder. (>= 0, <= 128)
    stream_period: 0.01                         # Real time: period of the stream thread; each tick sends what the actuator has played since (one integration step of samples per block by default). [s] (> 0.0, <= 0.1)
    stream_lead: 0.75                           # Real time: how far the stream runs ahead of the measurements it has received (samples in flight), for commands known in advance; at most the actuator's buffer_depth. A deeper lead rides out longer stalls of this host; a graceful abort takes effect after it. [s] (> 0.0, <= 4.0)
    hold_lead: 0.75                             # Real time: samples in flight kept when the stream can only hold (waiting for a target or a judgment). Restart loading waits at the initial state anyway, so a long lead costs nothing; the conventional RTHT pauses for it at every step, so keep it short there. [s] (> 0.0, <= 4.0)
    loop_spin: 0.0002                           # Real time: busy-wait before each stream tick, for precision at the cost of CPU (0: sleep only). [s] (>= 0.0, <= 0.001)
    diagnostics_period: 1.0                     # Period of the stream timing published on /diagnostics. [s] (>= 0.05, <= 60.0)
    peer_timeout: 60.0                          # Abort if the actuator does not connect, or stops answering, for this long. [s] (> 0.0, <= 86400.0)
    exit_on_finish: true                        # Exit once the test has finished or aborted.
    session: 0                                  # The run's session id (rlt run draws a random one): every rlt_msgs message this node publishes carries it, and messages of another session (another run in the same ROS domain, or stale samples of an earlier one) are dropped and counted. 0: a graph started by hand. (>= 0, <= 9223372036854775807)
    recorded: false                             # The run is recorded by recorder_node: the restart node watches its heartbeat (a dead or hung recorder stops the test), and every node waits for it to subscribe to its topics before it ends.
