"""Recorder of the RTHT-RLT graph: every topic to a rosbag2 bag (see :mod:`rlt_recorder.recording`)."""

import rlt_common  # noqa: F401 - first, before numpy loads: it lets OpenBLAS's idle threads sleep
