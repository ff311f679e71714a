"""Shared pieces of the RTHT-RLT graph.

The modules ``errors``, ``params`` and ``timebase`` are pure Python (no rclpy) and are used by every
package's core; ``qos`` and ``ros`` hold the thin rclpy glue used by the nodes.
"""

__version__ = '0.1.0'
