"""Restart-loading module of the RTHT-RLT graph.

Pure-Python core: :mod:`cycle_builder` (load/reset/wait command generation), :mod:`judgment` (the
repeatability check), :mod:`events` (what the cores report, their counters), :mod:`stream_core` (the stream
settings, segment queue and the base of both cores), :mod:`core` (the stream state machines for restart loading
and conventional RTHT), :mod:`params`. The rclpy node is :mod:`restart_node`; in real time its stream runs on the
deadline thread of :mod:`realtime_stream`.
"""

import rlt_common  # noqa: F401 - first, before numpy loads: it lets OpenBLAS's idle threads sleep
