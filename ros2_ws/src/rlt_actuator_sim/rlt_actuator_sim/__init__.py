"""Actuator and specimen side of the RTHT-RLT graph.

Pure-Python core: :mod:`actuator` (servo-hydraulic actuator model), :mod:`specimen` (viscous damper),
:mod:`hardware` (the one hardware interface with its simulated backend), :mod:`params`.
The rclpy node is :mod:`actuator_node`.
"""
