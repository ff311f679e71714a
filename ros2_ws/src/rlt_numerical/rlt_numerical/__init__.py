"""Numerical substructure of the RTHT-RLT graph.

Pure-Python core: :mod:`ground_motion` (records), :mod:`structure` (the frame model and the explicit
central-difference integrator, and the pure-numerical reference), :mod:`params` (node parameters).
The rclpy node is :mod:`numerical_node`.
"""
