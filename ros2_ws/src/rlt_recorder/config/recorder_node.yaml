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
