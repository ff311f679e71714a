# Parameters of recorder_node. Every topic of the graph to one rosbag2 bag.
# Units are SI; each value is the default declared by the node.
recorder_node:
  ros__parameters:
    bag_path: ""                                # Bag directory to create; it must not exist (required).
    storage: mcap                               # rosbag2 storage plugin. (mcap | sqlite3)
    run_config_file: ""                         # JSON file with the run's full configuration, stored in the bag (custom data and the latched rlt/run_config topic); empty for none.
    discovery_period: 0.1                       # How often the graph is searched for new topics. [s] (> 0.0, <= 10.0)
    history_depth: 1000                         # Reader history per topic: messages that may queue while the recorder is busy before the oldest is lost. (>= 1, <= 1000000)
    stop_after_nodes: ""                        # Comma-separated node names: stop once each has announced its publication counts (it has ended); empty: record until SIGINT or SIGTERM.
    pace_topics: "rlt/setpoints,rlt/measurements"  # Comma-separated topics whose written counts are reported on rlt/record_progress (the restart node paces its stream by them); empty for none.
    drain_time: 0.3                             # Quiet time without messages before the bag is closed on a stop. [s] (>= 0.0, <= 60.0)
    stop_timeout: 60.0                          # On a stop signal the recording goes on until every node of stop_after_nodes has ended (announced its counts; the supervisor says when their processes have all exited): at most this long, then the bag is closed anyway. [s] (>= 0.0, <= 3600.0)
    heartbeat_period: 0.1                       # Period of this node's heartbeat on rlt/heartbeat (the restart node stops the test when it falls silent). [s] (>= 0.01, <= 10.0)
    session: 0                                  # The run's session id (rlt run draws a random one): every rlt_msgs message this node publishes carries it, and messages of another session (another run in the same ROS domain, or stale samples of an earlier one) are dropped and counted. 0: a graph started by hand. (>= 0, <= 9223372036854775807)
    key_file: ""                                # The run key (rlt keygen; mode 0600): this node tags every setpoint block, measurement block, target and force it publishes (HMAC-SHA256) and refuses, counted, every one it receives that is unauthenticated or replayed (docs/multi_host.md). Empty: none is tagged or checked (a graph started by hand, warned at start).
