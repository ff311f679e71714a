# Parameters of numerical_node. The paper's SDOF frame under El Centro at 30 gal.
# Units are SI; each value is the default declared by the node.
numerical_node:
  ros__parameters:
    mass: 1620000.0                             # Frame mass M. [kg] (> 0.0)
    damping: 287900.0                           # Frame viscous damping C. [N*s/m] (>= 0.0)
    stiffness: 32000000.0                       # Frame stiffness K. [N/m] (> 0.0)
    dt: 0.01                                    # Integration time step of the central difference method. [s] (> 0.0, <= 10.0)
    ground_motion_file: "package://rlt_numerical/ground_motions/RSN6_IMPVALL.I_I-ELC180.AT2"  # Ground-motion record: a PEER .AT2 file, a two-column time/acceleration file, or a package:// URI.
    ground_motion_units: auto                   # Units of the record values; auto reads them from the AT2 header. (auto | g | m/s2 | gal)
    target_pga: 0.3                             # Peak ground acceleration after scaling; 0 keeps the record amplitude. [m/s^2] (>= 0.0, <= 100.0)
    duration: 37.0                              # Length of record to use; 0 uses all of it. [s] (>= 0.0, <= 100000.0)
    compute_delay: 0.023                        # Emulated computational delay per step: wall time in realtime mode, test time in accelerated mode. [s] (>= 0.0, <= 3600.0)
    clock: accelerated                          # Test clock: accelerated (as fast as possible, test-time stamps) or realtime (wall clock). (accelerated | realtime)
    wait_for_start: false                       # Wait for a call of the start service before computing the first target (the rlt command uses it to start once every recorder is connected).
    heartbeat_period: 0.1                       # Period of this node's heartbeat on rlt/heartbeat. [s] (>= 0.01, <= 10.0)
    heartbeat_timeout: 2.0                      # Silence of the restart node (after its first heartbeat) that ends the test here. [s] (>= 0.05, <= 3600.0)
    exit_on_finish: true                        # Exit once the test has finished or aborted.
    peer_timeout: 60.0                          # Give up if the restart node does not connect within this time. [s] (> 0.0, <= 86400.0)
