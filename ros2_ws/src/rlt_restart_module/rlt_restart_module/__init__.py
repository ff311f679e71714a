"""Restart-loading module of the RTHT-RLT graph.

Pure-Python core: :mod:`cycle_builder` (load/reset/wait command generation), :mod:`judgment` (the
repeatability check), :mod:`core` (the stream state machines for restart loading and conventional RTHT),
:mod:`params`. The rclpy node is :mod:`restart_node`.
"""
