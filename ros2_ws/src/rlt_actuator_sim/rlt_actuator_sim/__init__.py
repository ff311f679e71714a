"""Actuator and specimen side of the RTHT-RLT graph.

Pure-Python core: :mod:`actuator` (servo-hydraulic actuator model), :mod:`specimen` (viscous damper),
:mod:`hardware` (the one narrow hardware interface), :mod:`simulated` (its simulated backend), :mod:`playback`
(the look-ahead player), the UDP bridge (:mod:`protocol`, :mod:`channel`, :mod:`udp_link`, :mod:`udp_stream`,
:mod:`udp_upload`, :mod:`udp_bridge`), the controller emulator (:mod:`controller`, :mod:`controller_store`,
:mod:`emulator`), :mod:`params`. The rclpy node is :mod:`actuator_node`, over one driver (:mod:`driver`,
:mod:`block_driver`, :mod:`clocked_driver`, :mod:`forward_driver`, chosen by :mod:`drivers`) and its
publishers (:mod:`outputs`).
"""

import rlt_common  # noqa: F401 - first, before numpy loads: it lets OpenBLAS's idle threads sleep
