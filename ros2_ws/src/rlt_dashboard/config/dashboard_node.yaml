# dashboard_node: the live dashboard of a run (rlt run --dashboard writes one such file per run).
dashboard_node:
  ros__parameters:
    bind: "127.0.0.1"                           # Address the page is served on. Another than loopback shows the test to the network, read-only without the token.
    port: 8765                                  # TCP port of the page (0: a free one, said in url_file and the log). (>= 0, <= 65535)
    token_file: ""                              # File holding the controls' token (one line; mode 0600). Empty: a new token, printed with the URL. The stop button and every control need it.
    session: 0                                  # The run to show (its session id). 0: the newest run in the ROS domain. (>= 0, <= 9223372036854775807)
    key_file: ""                                # The run's key (rlt keygen): only authentic setpoints, measurements, targets and forces are shown, the others counted. Empty: nothing is checked (the page says so).
    plan_file: ""                               # The run's lab-time plan (rlt run --dashboard writes it) for the time left. Empty: extrapolated from the progress.
    url_file: ""                                # File the URL of the page is written to once it is served (empty: none).
    update_period: 0.5                          # Period of the page updates. [s] (>= 0.05, <= 10.0)
    cycle_points: 2000                          # Most samples of a cycle kept for display (a stride keeps them). (>= 16, <= 100000)
    history_points: 2000                        # Most points of a per-step series sent to the page (each bucket keeps its extremes). (>= 16, <= 100000)
