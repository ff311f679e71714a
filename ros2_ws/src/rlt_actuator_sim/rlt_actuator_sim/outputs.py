"""What the actuator node publishes besides its status: the measurements, the record of a return to rest after an
abort, and (real time) its driver's ``/diagnostics``."""

from __future__ import annotations

from rclpy.node import Node

from rlt_actuator_sim.driver import Diagnosis
from rlt_common import qos, topics
from rlt_common.convert import measurements_to_msg, setpoints_to_msg
from rlt_common.diagnostics import DiagnosticsPublisher
from rlt_common.modes import ClockMode
from rlt_common.ros import PublicationLedger
from rlt_common.stream import Measurements
from rlt_msgs.msg import MeasurementBlock, SetpointBlock


class ActuatorOutputs:
    """The actuator node's publishers (all through its ledger, so every message is counted for the record).

    Args:
        node: The actuator node.
        ledger: Its publication ledger.
        clock: The clock mode (the stream's QoS; ``/diagnostics`` exists in real time only).
        session: The run's session id.
        sample_period: Ts (s): a block is stamped with its first sample's test time.
    """

    def __init__(self, node: Node, ledger: PublicationLedger, clock: ClockMode, session: int,
                 sample_period: float) -> None:
        self.Ts = sample_period
        self.session = session
        self.measurements = ledger.publisher(MeasurementBlock, topics.MEASUREMENTS, qos.stream(clock))
        self.abort_setpoints = ledger.publisher(SetpointBlock, topics.ABORT_SETPOINTS, qos.RECORD)
        self.abort_measurements = ledger.publisher(MeasurementBlock, topics.ABORT_MEASUREMENTS, qos.RECORD)
        self.diag = DiagnosticsPublisher(node, ledger) if clock is ClockMode.REALTIME else None
        self._msg = MeasurementBlock(session=session)  # filled in place: one driver emits, from one thread

    def emit(self, m: Measurements) -> None:
        """One block's measurements on ``rlt/measurements``."""
        self.measurements.publish(measurements_to_msg(m, m.setpoints.sample_index * self.Ts, self._msg))

    def record_abort(self, m: Measurements) -> None:
        """The return to rest after an abort: its commands and what was measured."""
        self.abort_setpoints.publish(setpoints_to_msg(m.setpoints, self.Ts, session=self.session))
        self.abort_measurements.publish(measurements_to_msg(m, m.setpoints.sample_index * self.Ts,
                                                            session=self.session))

    def diagnose(self, got: Diagnosis | None) -> None:
        """The driver's status on ``/diagnostics`` (nothing when accelerated)."""
        if got is not None and self.diag is not None:
            self.diag.publish('playback', *got)
