"""Recorder of the RTHT-RLT graph: every topic to a rosbag2 bag (see :mod:`rlt_recorder.recording`)."""
