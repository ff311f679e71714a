# Parameters of numerical_node. The paper's SDOF frame under El Centro at 30 gal.
# Units are SI; each value is the default declared by the node.
numerical_node:
  ros__parameters:
    model: sdof                                 # Numerical model: sdof (mass, damping, stiffness), shear_building (stories of story_mass and story_stiffness, or model_file), matrices (M, K from model_file) or opensees (an OpenSeesPy model file). (sdof | shear_building | matrices | opensees)
    integrator: central_difference              # Time integrator: central_difference (explicit, conditionally stable: refused above its dt limit), cr (Chen-Ricles, unconditionally stable explicit) or alpha_os (alpha operator splitting; OpenSees AlphaOS with model opensees). (central_difference | cr | alpha_os)
    alpha: -0.05                                # HHT alpha of alpha_os (0: no numerical damping). (>= -0.3333333333333333, <= 0.0)
    mass: 1620000.0                             # model sdof: frame mass M. [kg] (> 0.0)
    damping: 287900.0                           # model sdof: frame viscous damping C. [N*s/m] (>= 0.0)
    stiffness: 32000000.0                       # model sdof: frame stiffness K. [N/m] (> 0.0)
    model_file: ""                              # Model file: .npz or NAME_K.mtx (shear_building, matrices), a Python file defining build(ops) (opensees); path relative to the case file, or a package:// URI.
    model_units: "N-m-s"                        # opensees: units of the model file (force-length-time, consistent: mass in force s^2/length); the target and the force are converted to SI at the boundary. (N-m-s | kip-in-s | kN-mm-s)
    stories: 5                                  # shear_building without model_file: number of stories. (>= 1, <= 1000000)
    story_mass: 324000.0                        # shear_building without model_file: mass of each floor. [kg] (> 0.0)
    story_stiffness: 100000000.0                # shear_building without model_file: stiffness of each story. [N/m] (> 0.0)
    damping_ratio: 0.02                         # Rayleigh damping ratio at rayleigh_mode_1 and rayleigh_mode_2 (shear_building, and matrices without C). (>= 0.0, <= 1.0)
    rayleigh_mode_1: 1                          # First mode given damping_ratio (1-based). (>= 1, <= 1000)
    rayleigh_mode_2: 2                          # Second mode given damping_ratio; equal to rayleigh_mode_1: mass-proportional damping. (>= 1, <= 1000)
    damper_dof: 1                               # DOF (1-based; floor for shear_building) the experimental damper acts on (shear_building, matrices). (>= 1, <= 100000000)
    damper_reference_dof: 0                     # DOF at the damper's other end; 0: the ground. (>= 0, <= 100000000)
    delay_includes_compute: false               # accelerated clock: a target is available after max(compute_delay, measured compute time) instead of compute_delay (realtime always is).
    dt: 0.01                                    # Integration time step of the numerical substructure. [s] (> 0.0, <= 10.0)
    ground_motion_file: "package://rlt_numerical/ground_motions/RSN6_IMPVALL.I_I-ELC180.AT2"  # Ground-motion record: a PEER .AT2 file, a two-column time/acceleration file, or a package:// URI.
    ground_motion_units: auto                   # Units of the record values; auto reads them from the AT2 header. (auto | g | m/s2 | gal)
    target_pga: 0.3                             # Peak ground acceleration after scaling; 0 keeps the record amplitude. [m/s^2] (>= 0.0, <= 100.0)
    duration: 37.0                              # Length of record to use; 0 uses all of it. [s] (>= 0.0, <= 100000.0)
    compute_delay: 0.023                        # Emulated computational delay per step: wall time in realtime mode, test time in accelerated mode. [s] (>= 0.0, <= 3600.0)
    clock: accelerated                          # Test clock: accelerated (as fast as possible, test-time stamps) or realtime (wall clock). (accelerated | realtime)
    wait_for_start: false                       # Wait for a call of the start service before computing the first target (the rlt command uses it to start once every recorder is connected).
    heartbeat_period: 0.1                       # Period of this node's heartbeat on rlt/heartbeat. [s] (>= 0.01, <= 10.0)
    heartbeat_timeout: 2.0                      # Silence of the restart node (after its first heartbeat) that ends the test here. [s] (>= 0.05, <= 3600.0)
    step_timeout: 600.0                         # Silence this node announces on rlt/heartbeat before a step's computation, in which a model that holds Python's GIL (OpenSeesPy) keeps its heartbeat thread from running: the first step announces this much, later ones 3 x the slowest step so far (at least 1 s, at most this); the restart node adds it to its heartbeat_timeout. 0: announce nothing. [s] (>= 0.0, <= 86400.0)
    exit_on_finish: true                        # Exit once the test has finished or aborted.
    peer_timeout: 60.0                          # Give up if the restart node does not connect within this time. [s] (> 0.0, <= 86400.0)
    session: 0                                  # The run's session id (rlt run draws a random one): every rlt_msgs message this node publishes carries it, and messages of another session (another run in the same ROS domain, or stale samples of an earlier one) are dropped and counted. 0: a graph started by hand. (>= 0, <= 9223372036854775807)
    recorded: false                             # The run is recorded by recorder_node: the restart node watches its heartbeat (a dead or hung recorder stops the test), and every node waits for it to subscribe to its topics before it ends.
    key_file: ""                                # The run key (rlt keygen; mode 0600): this node tags every setpoint block, measurement block, target and force it publishes (HMAC-SHA256) and refuses, counted, every one it receives that is unauthenticated or replayed (docs/multi_host.md). Empty: none is tagged or checked (a graph started by hand, warned at start).
    resume_file: ""                             # The resume point of an interrupted run (an .npz that rlt resume writes from the bag, rlt_common.resume): the numerical node re-integrates with its recorded forces, the restart node restores its core at the end of the last accepted cycle. Empty: a test from step 0.
