"""Publishing stream timing on ``/diagnostics`` (``diagnostic_msgs/DiagnosticArray``).

Each real-time loop publishes one ``DiagnosticStatus`` per period: ``name`` is ``<node>: <loop>``,
``hardware_id`` the node, and every figure a ``KeyValue`` whose key carries its unit (``_s`` seconds,
``_samples``; counts have none). Values are numbers written with 9 significant digits, or the lateness
histogram in the sparse form of :func:`rlt_common.looptiming.encode_histogram`.
"""

from __future__ import annotations

from collections.abc import Mapping

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node

from rlt_common import qos, topics
from rlt_common.ros import PublicationLedger

#: Levels of ``DiagnosticStatus`` (its ``byte`` field).
OK, WARN, ERROR = 0, 1, 2


def _text(value: float | int | str) -> str:
    if isinstance(value, str):
        return value
    if isinstance(value, bool) or isinstance(value, int):
        return str(int(value))
    return f'{float(value):.9g}'


class DiagnosticsPublisher:
    """One node's writer of ``/diagnostics`` (counted by its ledger, so the recorder checks for loss)."""

    def __init__(self, node: Node, ledger: PublicationLedger) -> None:
        self._node = node
        self._pub = ledger.publisher(DiagnosticArray, topics.DIAGNOSTICS, qos.DIAGNOSTICS)

    def publish(self, loop: str, level: int, message: str, values: Mapping[str, float | int | str]) -> None:
        """Publish one status ``<node>: <loop>`` with ``values``."""
        st = DiagnosticStatus()
        st.level = bytes([level])
        st.name = f'{self._node.get_name()}: {loop}'
        st.hardware_id = self._node.get_name()
        st.message = message
        st.values = [KeyValue(key=k, value=_text(v)) for k, v in values.items()]
        arr = DiagnosticArray()
        arr.header.stamp = self._node.get_clock().now().to_msg()
        arr.status = [st]
        self._pub.publish(arr)
